"""pincal's version, in a module of its own so that any stage can read it without importing the package root."""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("pincal")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"
