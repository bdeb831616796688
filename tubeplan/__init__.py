"""tubeplan: tube-certified motion planning with learned robust contraction metrics."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tubeplan")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"
