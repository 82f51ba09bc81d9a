"""reflectorcli: plan, check and dry-run reflector-based laser navigation for warehouse AGVs."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("reflectorcli")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
