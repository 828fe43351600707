"""The bench host in a browser (``ehss host``): live scopes, arm/start/stop/reset, gain tuning
and the fault log of a running target, like Simulink External Mode's host side.

:mod:`ehss.host.app` is a small ASGI application (starlette, served by uvicorn) that connects
to a target's host link (:mod:`ehss.realtime.host`, the TCP control port of ``ehss rt run
--host-link``) and serves one page, its script and the plotting library (uPlot, MIT, shipped in
``ehss/host/static``: nothing is fetched at run time) on the loopback. The page talks to the
application over one WebSocket; the application polls the target (``scope``: min/max per bin
of the logged ticks, decimated on the target from its log ring in the link's thread, so the
tick never pushes anything) and forwards the page's commands through the link's own
``arm``/``start``/``stop``/``reset``/``set``.

Needs the ``host`` extra: ``pip install 'ehss[host]'``.
"""

from __future__ import annotations

__all__ = ["app"]
