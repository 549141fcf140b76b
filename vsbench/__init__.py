"""vsbench: a plugin-based benchmark for CNN relative-pose regressors in visual servoing."""

from importlib.metadata import PackageNotFoundError, version

from vsbench.hookspecs import hookimpl

try:
    __version__ = version("vsbench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__", "hookimpl"]
