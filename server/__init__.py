"""influence-study: the platform's server side (simulation, planners, study engine, API)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("influence-study")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0"
