"""The installed version of tubeplan (from the package metadata), for the records and files that name it."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tubeplan")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"
