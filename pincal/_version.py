"""pincal's version, in a module of its own so that any stage can read it without importing the package root.

The one place the version is written: pyproject.toml reads it from here (hatch's version
source), so that the installed metadata and ``pincal.__version__`` agree without importing
``importlib.metadata`` (and ``email``) on every start of the command line.
"""

__version__ = "0.1.0"
