"""tubeplan: tube-certified motion planning with learned robust contraction metrics."""

from tubeplan.version import __version__ as __version__


def load_model(path, trust_unverified: bool = False):
    """Load a tubeplan model file (see :func:`tubeplan.certify.models.model_file.load_model`)."""
    from tubeplan.certify.models.model_file import load_model as _load_model

    return _load_model(path, trust_unverified=trust_unverified)


def fit(system: str, config=None, **options):
    """Train (or, for ``method: rccm``, search) a model of ``system``, choose its contraction
    rate, verify it and record its tubes: see :func:`tubeplan.fitting.fit` for ``options``.
    ``config`` is a TrainConfig, an RCCMConfig or a mapping of their fields (default: the
    paper's NN-RCCM settings). The models the config names (``init_from``, ``teacher``) and a
    system's learned parameters are read from disk here, unless ``options`` pass them."""
    from tubeplan.certify.methods import make_config
    from tubeplan.certify.models.model_file import load_fit_inputs
    from tubeplan.fitting import fit as _fit

    if config is None or isinstance(config, dict):
        config = make_config(dict(config or {}) | {"system": system})
    elif config.system != system:
        raise ValueError(f"fit({system!r}, ...): the config is for {config.system!r}")
    inputs = load_fit_inputs(config, need_init=options.get("state") is None)
    return _fit(config, **(inputs | options))
