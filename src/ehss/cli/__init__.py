"""The ``ehss`` command line (``reproduce``, ``simulate``, ``compare``); see
:mod:`ehss.cli.main`. Scenario files and their units: :mod:`ehss.cli.config`."""

from ehss.cli.main import main

__all__ = ["main"]
