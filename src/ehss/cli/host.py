"""``ehss host``: the bench host in a browser for a running target (:mod:`ehss.host.app`).

::

    ehss rt run examples/bench.toml --backend mock --host-link 47011 --out out/rt
    ehss host --link-port 47011            # serves http://127.0.0.1:8765/ on the loopback

Another address than the loopback needs ``--allow-remote`` and ``--token`` (clients not on
the loopback then open ``http://HOST:PORT/?token=...``).
"""

from __future__ import annotations

import sys

from ehss.cli.common import port_number, positive_seconds

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def register(sub) -> None:
    h = sub.add_parser("host", help="the bench host in a browser: live scopes, arm/start/"
                       "stop/reset, gain tuning and the fault log of a running target",
                       description="Serve a page for the target's host link (ehss rt run "
                       "--host-link PORT) on the loopback (see ehss.host.app).")
    h.add_argument("--link-port", type=port_number, default=47011,
                   help="the target's host-link port (default 47011)")
    h.add_argument("--link-address", default="127.0.0.1",
                   help="the target's address (default: the loopback)")
    h.add_argument("--link-token", default=None, help="the target link's shared token")
    h.add_argument("--port", type=port_number, default=8765,
                   help="the page's HTTP port (default 8765; 0: any free port)")
    h.add_argument("--address", default="127.0.0.1",
                   help="address to serve on (default: the loopback; any other needs "
                        "--allow-remote and --token)")
    h.add_argument("--allow-remote", action="store_true",
                   help="required to serve an address other than the loopback")
    h.add_argument("--token", default=None,
                   help="token a client not on the loopback must give (?token=...)")
    h.add_argument("--bin", type=int, default=10, metavar="TICKS",
                   help="ticks per scope bin, min and max kept (default 10)")
    h.add_argument("--rate", type=positive_seconds, default=20.0, metavar="HZ",
                   help="polls of the target per second while a page is open (default 20)")
    h.set_defaults(func=cmd_host)


def cmd_host(args) -> int:
    import socket

    from ehss.errors import ConfigError

    try:
        import uvicorn

        from ehss.host.app import HostApp, TargetLink
    except ImportError as exc:
        raise ConfigError(f"ehss host needs the host extra (pip install 'ehss[host]'): {exc}",
                          path="host") from None
    if args.address not in LOOPBACK and not (args.allow_remote and args.token):
        raise ConfigError(f"--address {args.address}: the host serves the loopback unless "
                          "--allow-remote and --token are given", path="address")
    if args.bin < 1:
        raise ConfigError("--bin must be >= 1 tick", path="bin")
    fam = socket.AF_INET6 if ":" in args.address else socket.AF_INET
    sock = socket.socket(fam, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((args.address, args.port))
    except OSError as exc:  # a busy port: one line naming it, exit 2
        from ehss.cli.rt import bind_error

        sock.close()
        raise bind_error("--port", "the host page's HTTP", args.address, args.port,
                         exc) from None
    port = sock.getsockname()[1]
    hosts = () if args.address in LOOPBACK else (args.address,)
    host = HostApp(TargetLink(args.link_port, args.link_address, args.link_token),
                   token=args.token, hosts=hosts, bin=args.bin, rate=args.rate)
    shown = f"[{args.address}]" if fam == socket.AF_INET6 else args.address
    print(f"ehss host on http://{shown}:{port}/ for the target link "
          f"{args.link_address}:{args.link_port}", flush=True)
    config = uvicorn.Config(host.app, log_level="warning", ws="websockets-sansio"
                            if _has_sansio() else "auto", lifespan="off")
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    print("ehss host stopped", file=sys.stderr)
    return 0


def _has_sansio() -> bool:
    try:
        from uvicorn.protocols.websockets import websockets_sansio_impl  # noqa: F401
    except ImportError:
        return False
    return True
