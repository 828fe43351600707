"""ehss: electro-hydraulic servo systems toolkit."""

from ehss._version import __version__

__all__ = ["__version__"]
