"""tubeplan: tube-certified motion planning with learned robust contraction metrics."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tubeplan")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"


def load_model(path, trust_unverified: bool = False):
    """Load a tubeplan model file (see :func:`tubeplan.certify.model_file.load_model`)."""
    from tubeplan.certify.model_file import load_model as _load_model

    return _load_model(path, trust_unverified=trust_unverified)
