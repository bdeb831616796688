"""The library call that produces a certified model: ``tubeplan.fit(system, config) -> Model``.

    model = tubeplan.fit("pvtol", TrainConfig(outputs=["position", "input"], epochs=20))
    model.tubes["position"].alpha, model.verification.certified

For the learned methods (NN-RCCM, NN-CCM) it trains, chooses the contraction rate on a
selection set of its own, verifies (budget 0: fresh samples and the gradient falsifier) and
records the tubes; for RCCM-P it runs the SDP line search, verifies and, where the structure
allows it, proves the conditions over the continuum. Nothing is written to disk and nothing is
printed: ``on_epoch`` and ``log`` are the caller's hooks (the CLI writes checkpoints and prints
there). Nothing is read either: the models a config names (``init_from``, ``teacher``) and the
learned parameters of a system come in as values (``certify.models.model_file.load_fit_inputs`` reads them;
``tubeplan.fit`` does that for you).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from tubeplan.certify.certification.falsifier import FalsifierSettings
from tubeplan.certify.learning.trainer import TrainConfig, TrainingState, train, training_rate
from tubeplan.certify.methods import get_method
from tubeplan.certify.models.values import LearnedModel, RCCMModel, model_record
from tubeplan.certify.rccm.sdp import RCCMConfig
from tubeplan.records import TubeRow, VerificationReport
from tubeplan.systems import ControlAffineSystem

if TYPE_CHECKING:
    from typing import TypeAlias

    from tubeplan.experimental.gain_form import GainFormConfig, GainFormModel

    FittedModel: TypeAlias = LearnedModel | RCCMModel | GainFormModel
    """What fit returns and load_model reads (the methods of tubeplan.certify.methods)."""

STATISTICAL_BUDGET = 0.01
"""The budget of the recorded tubes of a learned model that has no budget-0 tube."""


@dataclass(frozen=True)
class VerificationSettings:
    """How the fitted model is verified. ``budget`` is the violation budget of the tubes that are
    recorded for the planner: None records the budget-0 tubes where the verifier finds them (and
    the 1% statistical row, labelled so, where it does not); RCCM-P always records budget 0."""

    samples: int = 1_000_000
    falsifier: FalsifierSettings | None = field(default_factory=FalsifierSettings)
    budget: float | None = None
    continuum: bool = True
    """RCCM-P: prove the conditions over the continuum by cell bounds (certify.continuum)."""
    max_depth: int = 6
    lambda_selection_samples: int = 20_000


def lambda_candidates(config: TrainConfig) -> tuple[float, ...]:
    """Rates the certificate may be evaluated at: fractions of the trained lam, up to the rate C1
    was trained at (the training rate includes the margin)."""
    top = training_rate(config)
    return tuple(
        sorted(
            {round(config.lam * f, 6) for f in (0.2, 0.4, 0.6, 0.8, 1.0)}
            | {round(0.5 * (config.lam + top), 6), round(top, 6)}
        )
    )


def continuum_consistency(model: FittedModel, report: dict[str, Any], continuum) -> None:
    """With a continuum certificate, sigma_c is that of its proven tubes (the sampled budget-0
    tubes lie below them): the report's ``consistent_sigma`` is replaced accordingly."""
    if continuum is None or not continuum.certified:
        return
    from tubeplan.certify.certification.tubes import consistent_sigma

    alphas = {name: tube["alpha"] for name, tube in continuum.claimed_tubes().items()}
    report["consistent_sigma"] = consistent_sigma(
        model.system, alphas, report["error_box"], bool(report["clip_to_domain"]), float(model.sigma)
    )
    report["consistent_sigma"].update(budget=0.0, basis="the continuum certificate's tubes")


def record_verification(model: FittedModel, report: dict[str, Any], budget: float | None, continuum=None) -> None:
    """The verification, and the tubes the planner will use, into the model's record. With a
    continuum certificate the claim is its tubes at budget 0 (the sampled budget-0 row is only a
    lower bound of the true requirement), or none where it is not certified."""
    if continuum is not None:
        claimed = continuum.claimed_tubes(report["q_not_negative_fraction"])
        tube_budget = 0.0
        continuum_consistency(model, report, continuum)
    else:
        tube_budget = (0.0 if report["budget0"]["certified"] else STATISTICAL_BUDGET) if budget is None else budget
        claimed = {name: by_budget[str(tube_budget)] for name, by_budget in report["tubes"].items()}
    model.record.verification = VerificationReport.from_data(report)
    model.record.tubes = {name: TubeRow.from_data(row) for name, row in claimed.items()}
    model.record.tube_budget = tube_budget


def fit(
    config: TrainConfig | RCCMConfig | GainFormConfig,
    *,
    verification: VerificationSettings | None = None,
    system: ControlAffineSystem | None = None,
    init: FittedModel | None = None,
    teacher: FittedModel | None = None,
    state: TrainingState | None = None,
    on_epoch: Callable[[TrainingState], None] | None = None,
    log: Callable[[str], None] | None = None,
    provenance: dict[str, Any] | None = None,
) -> FittedModel:
    """Train (or search) the model ``config`` describes, verify it and record its tubes.

    ``system``: the system instance (required for one built from learned parameters; default
    ``get_system(config.system)``); ``init``: the starting networks (the model ``config.init_from``
    names; required when it names one and no ``state`` is given); ``teacher``: the model
    ``config.teacher`` names (objective distill); ``state``: a training state to resume;
    ``on_epoch``: called after each epoch with the state;
    ``log``: receives one-line progress messages; ``provenance``: stored in the record as is.
    """
    fit_method = get_method(config.method).part("fit")
    return fit_method(
        config,
        verification=verification or VerificationSettings(),
        say=log or (lambda message: None),
        provenance=provenance,
        system=system,
        init=init,
        teacher=teacher,
        state=state,
        on_epoch=on_epoch,
    )


def fit_learned(
    config: TrainConfig,
    *,
    verification: VerificationSettings,
    say: Callable[[str], None],
    provenance: dict[str, Any] | None,
    system: ControlAffineSystem | None,
    init: FittedModel | None = None,
    teacher: FittedModel | None = None,
    state: TrainingState | None = None,
    on_epoch: Callable[[TrainingState], None] | None = None,
) -> LearnedModel:
    """The learned methods' fit (NN-RCCM-P, NN-CCM): train, choose lambda (NN-RCCM-P), verify, record."""
    from tubeplan.certify.certification.verify import select_lambda, verify

    if init is None and config.init_from and state is None:
        raise ValueError(
            f"init_from names {config.init_from}: pass that model as init= (model_file.load_fit_inputs reads it)"
        )
    if init is not None and not isinstance(init, LearnedModel):
        raise ValueError(f"{config.init_from or 'init'}: an RCCM-P model, whose networks cannot start a training")
    if config.objective == "distill" and config.teacher and teacher is None:
        raise ValueError(
            f"teacher names {config.teacher}: pass that model as teacher= (model_file.load_fit_inputs reads it)"
        )
    system = config.build_system(system)
    state = train(config, state, on_epoch=on_epoch, init=init, teacher=teacher, system=system)
    record: dict[str, Any] = {"config": config.model_dump(), "history": state.history}
    if provenance is not None:
        record["provenance"] = provenance
    model = LearnedModel(
        system,
        state.metric.double(),
        state.controller.double(),
        config.lam,
        config.sigma,
        config.w_lb,
        model_record(system, record),
    )
    if config.method == "nnrccm":
        selection_budget = STATISTICAL_BUDGET if verification.budget is None else verification.budget
        best, scores = select_lambda(
            model,
            lambda_candidates(config),
            config.outputs,
            budget=selection_budget,
            samples=verification.lambda_selection_samples,
        )
        model.record.lambda_selection = {"trained_at": config.lam, "scores": scores, "chosen": best}
        model.lam = best
        say(f"contraction rate for the certificate: {best:g} (selection set; trained at {config.lam:g})")
    report = verify(model, samples=verification.samples, falsifier=verification.falsifier)
    record_verification(model, report, verification.budget)
    return model


def fit_rccm(
    config: RCCMConfig,
    *,
    verification: VerificationSettings,
    say: Callable[[str], None],
    provenance: dict[str, Any] | None,
    system: ControlAffineSystem | None,
    init: FittedModel | None = None,
    teacher: FittedModel | None = None,
    state: TrainingState | None = None,
    on_epoch: Callable[[TrainingState], None] | None = None,
) -> RCCMModel:
    """RCCM-P's fit: the SDP line search, verified (and proven over the continuum where it can be)."""
    import torch

    from tubeplan.certify.certification.continuum import certify_continuum
    from tubeplan.certify.certification.verify import verify
    from tubeplan.certify.rccm.polynomial import PolynomialMetric
    from tubeplan.certify.rccm.sdp import metric_states, search_metric

    system = config.build_system(system)  # restricted to config.certified_domain
    sigma = system.sigma if config.sigma is None else config.sigma
    say(
        f"RCCM-P SDP: {system.name}, degree {config.degree} in "
        f"{', '.join(system.state_names[i] for i in metric_states(system))}, "
        f"grid {config.grid} per state, output {'+'.join(config.outputs)}, sigma {sigma:g}"
    )

    def on_solve(result) -> None:
        say(f"  lambda {result.lam:g}: {result.status}, alpha on the grid {result.alpha:.4g} ({result.seconds:.1f} s)")

    def on_round(entry) -> None:  # the cutting-plane scheme's rounds
        say(
            f"    lambda {entry['lam']:g} round {entry['round']}: {entry['c1_points']:,} C1d points, "
            f"{entry['status']}, alpha {entry.get('alpha', float('inf')):.4g}, worst lambda_max(C1d) off the "
            f"points {entry.get('worst_c1', float('nan')):+.3g}, {entry.get('c1_added', 0)} added "
            f"({entry['solve_seconds']:.1f} s solve)"
        )

    search = search_metric(config, on_solve=on_solve, system=system, on_round=on_round)
    say(
        f"  gridded: {', '.join(search.coordinates['grid']) or '-'}; vertices: "
        f"{', '.join(search.coordinates['vertex']) or '-'}"
    )
    best = search.best
    metric = PolynomialMetric(search.basis, torch.as_tensor(best.W_coefficients), torch.as_tensor(best.Y_coefficients))
    record: dict[str, Any] = {
        "config": config.model_dump() | {"error_box": 1.0, "clip_to_domain": True},
        "sdp": {
            "solves": [s.summary() for s in search.solves],
            "chosen_lam": best.lam,
            "coordinates": search.coordinates,
            "grid_alpha": best.alpha,
            "grid_mu": best.mu,
        },
    }
    if provenance is not None:
        record["provenance"] = provenance
    model = RCCMModel(system, metric, best.lam, sigma, config.w_min, model_record(system, record))
    report = verify(model, samples=verification.samples, falsifier=verification.falsifier)
    continuum = None
    if verification.continuum and config.continuum:
        continuum = certify_continuum(model, outputs=list(report["tubes"]), max_depth=verification.max_depth)
        report["continuum"] = continuum.as_dict()
        continuum_consistency(model, report, continuum)
    record_verification(model, report, 0.0 if verification.budget is None else verification.budget, continuum)
    return model
