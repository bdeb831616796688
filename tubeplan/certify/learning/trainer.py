"""Joint training of the controller and the dual metric (NN-RCCM), judged by verified tubes.

Two objectives:
- ``paper``: eq. 16 of the paper, random-projection penalties L_PD on -C1, C2, -C3, the
  Frobenius norm of C4 and alpha, with trainable positive alpha and mu.
- ``eigen`` (default): hinges on eigenvalues, relu(lambda_max(C1) + margin) and
  relu(lambda_max(C3) + margin), with mu fixed to 1 (the metric's scale is free, docs/design.md
  section 5) and a smooth maximum (power mean) of the per-sample tube requirement
  b_i = lambda_max(Ccl W Ccl^T) / lambda for the training output; violating samples from a
  fresh draw are mined into the training set after every epoch.
- ``tail``: the certified tube itself. At a violation budget the verifier's tube is
  sqrt(quantile(mu_i) quantile(b_i)) (docs/design.md section 5), so this objective computes mu_i by
  its Schur complement wherever Q is safely negative definite, hinges lambda_max(Q) elsewhere,
  and minimises sqrt(CVaR(mu_i) CVaR(b_i)) over the top ``tail_fraction`` of each batch: the
  samples that set the tube, rather than the single worst one that the budget drops anyway.
  It is meant to refine a model that already satisfies the conditions (an ``eigen`` model).
The training loss is not the goal: :mod:`tubeplan.certify.certification.verify` is.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from tubeplan.certify.certification.conditions import (
    SampleTerms,
    ccm_matrices,
    mu_requirement,
    sample_terms,
)
from tubeplan.certify.certification.tubes import Samples, draw_samples, error_half_widths
from tubeplan.certify.learning.linear_start import apply_linear_start, linear_start
from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.learning.objectives import BatchTerms, largest_eigenvalues, objective_for
from tubeplan.systems import get_system
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.sets import set_names, with_sets

if TYPE_CHECKING:
    from tubeplan.certify.models.values import RCCMModel


class TrainConfig(BaseModel):
    """Training settings; the defaults are the paper's hyperparameters where it has them."""

    model_config = ConfigDict(extra="forbid")

    system: str = "pvtol"
    method: Literal["nnrccm", "nnccm"] = "nnrccm"
    """nnrccm: the robust conditions C1 (with w) and the tube; nnccm: the C3M-style baseline
    (contraction at rate 2 lambda without disturbance, C3, C4 and W <= w_ub I)."""
    w_ub: float = Field(10.0, gt=0)
    """Upper bound on W for NN-CCM (C3M's default); its tube is sqrt(w_ub / w_lb) eps / lambda."""
    outputs: list[str] = Field(default_factory=lambda: ["position"], min_length=1)
    """Training output z: one or more named outputs stacked (``position``, ``input``, or a state
    by name such as ``phidot``)."""
    output_weights: dict[str, float] = Field(default_factory=dict)
    """Weights of the stacked outputs' rows (default 1): the training tube bounds weight x each
    output's tube, so ``{phidot: 0.5}`` asks for a phidot tube up to twice the others. State rows
    are how the tubes of the states the planner constrains are kept small enough to plan with."""
    certified_domain: dict[str, tuple[float, float]] | None = None
    """X_cert: [low, high] replacing the paper's X on the named states. The certificate is claimed
    over X_cert, and the planner keeps the actual state in it (default: the paper's X)."""
    sets: str = "paper"
    """The system's sets (X, U, X0, Xe0): ``paper``, or a named variant where the paper's are
    inconsistent (``corrected``; see ``tubeplan.systems.sets``). Recorded in the model file and
    applied on load; ``certified_domain`` then narrows the variant's X."""
    objective: Literal["eigen", "paper", "tail", "distill"] = "eigen"
    """eigen: C1 hinged with mu = 1 and a smooth maximum of b_i; tail: the certified tube itself,
    sqrt(CVaR(mu_i) CVaR(b_i)) over the top ``tail_fraction`` of each batch, with Q hinged."""
    tail_fraction: float = Field(0.02, gt=0, le=1)
    """Tail objective: the share of each batch whose mean requirement (mu_i and b_i, each) is
    minimised. The verified tube at a violation budget is set by that quantile, not by the
    largest sample, so training the maximum spends the networks on samples the budget drops."""
    lam: float = Field(0.5, gt=0)
    w_lb: float = Field(0.1, gt=0)
    sigma: float = Field(1.0, ge=0)
    lr: float = Field(1e-3, gt=0)
    lr_schedule: Literal["constant", "cosine"] = "constant"
    """cosine: the learning rate falls from lr to lr_final along half a cosine over the epochs,
    so that the last epochs settle the margins instead of trading them against the tube."""
    lr_final: float = Field(1e-5, ge=0)
    samples: int = Field(130_000, ge=1)
    batch_size: int = Field(1024, ge=1)
    epochs: int = Field(15, ge=0)
    error_box: float | dict[str, float] | Literal["full"] = 1.0
    """The error set of x - x*: a half-width in every state, per-state half-widths by name (the
    others 1.0), or ``full`` (x and x* independent in X_cert; needs ``clip_to_domain``). A state's
    tube must lie inside it for the certificate to cover the actual state (sigma_c)."""
    clip_to_domain: bool = True
    """Draw x inside X (on the dynamics states) as well: the conditions are needed where the
    actual state can be, the certified domain, not beyond it."""
    state_anchored_fraction: float = Field(0.0, ge=0, le=1)
    """Share of the training samples drawn with the roles of x and x* swapped (x uniform in X,
    x* uniform in the error box around it, inside X): the same pairs, with more of them where x
    is near the boundary of X. The paper's draw is thinnest there, and that is where the tail
    of the C1 requirement sits (PVTOL: |vz| near 1). Mining and verification keep the paper's
    draw."""
    margin: float = Field(0.01, ge=0)
    """Eigenvalue margin of the hinges (eigen objective)."""
    q_weight: float = Field(1.0, ge=0)
    """Tail objective: weight of the hinge relu(lambda_max(Q) + margin) against the tube term."""
    lam_margin: float = Field(0.1, ge=0)
    """The eigen objective trains C1 and C3 at lam + lam_margin, a margin relative to M."""
    train_mu: bool = False
    """Eigen objective: mu is trained (positive, log-parametrised) instead of fixed at 1, and the
    tube term is mu times the smooth maximum of b_i (alpha^2 = mu* b* at the best scale). The
    metric's scale is only free up to w_lb, so a starting metric (init_from) whose mu
    requirement is far from 1 keeps its scale; mu then starts at that requirement."""
    c3_weight: float = Field(0.1, ge=0)
    tube_warmup_epochs: float = Field(5.0, ge=0)
    """Epochs over which the tube weight ramps up from 0 (the conditions first); counted in
    absolute epochs so that resuming with more epochs continues the same schedule."""
    tube_weight: float = Field(0.05, ge=0)
    tube_power: float = Field(8.0, ge=1)
    projections: int = Field(16, ge=1)
    """Random unit vectors per sample for L_PD (paper objective)."""
    mining_samples: int = Field(20_000, ge=0)
    """Fresh samples checked after each epoch; the violating ones join the training set."""
    falsifier_starts: int = Field(0, ge=0)
    """Counterexample-guided training: before each epoch the gradient falsifier climbs
    lambda_max(Q) (at the training rate) from this many starts on the current networks, and its
    end points join a replay buffer that is part of the epoch's training set (0: off). Random
    draws almost never land where the conditions fail; the falsifier goes there."""
    falsifier_tail_starts: int = Field(0, ge=0)
    """Also climb log mu_i and log b_i of each training output (each block of ``outputs`` on its
    own, unweighted) from this many starts per objective: the points that set the budget-0 tube,
    which the tail objective then trains on (0: only lambda_max(Q) is searched)."""
    falsifier_refine: bool = False
    """Then restart the mu and b climbs from the worst of all those end points (as the verifier
    does, :attr:`FalsifierSettings.refine_rounds`): the Q climb ends nearest the edge where mu_i
    grows without bound, so the points that set the verified budget-0 tube are found there."""
    falsifier_iters: int = Field(15, ge=1)
    """Ascent steps of each of those searches."""
    replay_size: int = Field(20_000, ge=1)
    """Falsifier points kept (the newest); older counterexamples drop out."""
    boundary_fraction: float = Field(0.0, ge=0, lt=1)
    """Share of the fixed training set drawn face-heavy (coordinates of x, x* and u* on faces of
    their intervals, w on the sphere; see SampleDomain.sample), where the failures live."""
    hidden: list[int] = Field(default_factory=lambda: [128, 128])
    metric_unactuated_only: bool = False
    """Let every block of W read only the unactuated states (PVTOL: phi, vx), like the RCCM-P
    metric, so that Wdot does not involve the controller."""
    teacher: str | None = None
    """Distill objective: a model with an explicit differential gain (an RCCM-P model file) whose
    metric W(x) (rescaled so that it clears w_lb; the error is measured in the teacher's own metric,
    ||W_t^-1/2 W W_t^-1/2 - I||) and gain K(x) = Y W^-1 the networks are fitted to: a start at
    the SDP's frontier that the tail objective then refines under the learned model's own
    conditions (the caller passes the loaded model to ``train``). Measured on PVTOL, it does not
    give one: the Jacobian of u* + phi2 tanh(phi1 (x - x*)) depends on x - x* and cannot equal
    K(x) over the error box (docs/verification.md)."""
    train_controller: bool = True
    """False: the controller is held as it starts (``init_from``'s) and only the metric (and the
    multipliers) are trained: a certificate of its own for the chosen ``outputs`` of a controller
    that is already certified (issue 27's several certificates for one controller)."""
    init_from: str | None = None
    """A model file whose networks start the training (same sizes), e.g. an NN-CCM model: a
    metric that already contracts robustly, which the tube objective then shapes."""
    linear_start: bool = False
    """Start the networks from the linearisation at the equilibrium (an LQR gain and the constant
    metric of its closed loop, :mod:`tubeplan.certify.learning.linear_start`), which certify the training
    rate near the equilibrium before training; random networks start far from any certificate,
    and on the rope training never found one from there. Not with ``init_from``."""
    seed: int = 0

    @field_validator("error_box")
    @classmethod
    def _positive_error_box(cls, value):
        values = value.values() if isinstance(value, dict) else [] if value == "full" else [value]
        if any(not (math.isfinite(v) and v > 0) for v in values):
            raise ValueError(f"error_box half-widths must be positive and finite, got {value}")
        return value

    @model_validator(mode="after")
    def _known_sets(self) -> TrainConfig:
        if self.sets not in set_names(self.system):
            raise ValueError(f"{self.system}: unknown sets {self.sets!r}; known: {', '.join(set_names(self.system))}")
        return self

    @model_validator(mode="after")
    def _one_start(self) -> TrainConfig:
        if self.linear_start and self.init_from:
            raise ValueError("linear_start and init_from both name a start for the networks: choose one")
        return self

    @model_validator(mode="after")
    def _full_error_set_is_clipped(self) -> TrainConfig:
        if self.error_box == "full" and not self.clip_to_domain:
            raise ValueError("error_box 'full' draws x anywhere in X_cert: it needs clip_to_domain true")
        return self

    def build_system(self, system: ControlAffineSystem | None = None) -> ControlAffineSystem:
        """The system over its certified domain X_cert; unknown names, outputs and bad intervals raise.
        ``system``: the instance to restrict (needed for a system built from learned parameters,
        see ``tubeplan.files.load_system``); default ``get_system(self.system)``."""
        if system is None:
            system = get_system(self.system)
        elif system.name != self.system:
            raise ValueError(f"the config is for {self.system!r}, the system given is {system.name!r}")
        domain = {k: list(v) for k, v in (self.certified_domain or {}).items()}
        system = with_sets(system, self.sets).with_domain(domain)
        system.output(self.outputs, self.output_weights)  # unknown outputs and stray weights fail here
        return system


@dataclass
class TrainingState:
    metric: DualMetric
    controller: TrackingController
    log_alpha: torch.nn.Parameter
    log_mu: torch.nn.Parameter
    optimiser: torch.optim.Optimizer
    epoch: int = 0
    history: list[dict[str, float]] = field(default_factory=list)
    mined: Samples | None = None
    """Violating samples added to the training set so far (kept in checkpoints)."""
    replay: Samples | None = None
    """The falsifier's counterexamples, the newest ``replay_size`` (kept in checkpoints)."""
    teacher: tuple[RCCMModel, float] | None = None
    """Distill objective: the teacher model and the scale of its metric (not checkpointed)."""


def build_state(config: TrainConfig, system: ControlAffineSystem) -> TrainingState:
    torch.manual_seed(config.seed)
    metric = DualMetric(system, config.w_lb, tuple(config.hidden), config.metric_unactuated_only)
    controller = TrackingController(system, tuple(config.hidden))
    log_alpha = torch.nn.Parameter(torch.tensor(0.0))
    log_mu = torch.nn.Parameter(torch.tensor(0.0))
    trained = list(controller.parameters()) if config.train_controller else []
    params = list(metric.parameters()) + trained + [log_alpha, log_mu]
    optimiser = torch.optim.Adam(params, lr=config.lr)
    return TrainingState(metric, controller, log_alpha, log_mu, optimiser)


def training_rate(config: TrainConfig) -> float:
    """The contraction rate C1 and C3 are trained at: lam + lam_margin, except for the paper's
    objective, which trains at lam itself."""
    return config.lam + (config.lam_margin if config.objective != "paper" else 0.0)


def batch_loss(
    config: TrainConfig,
    system: ControlAffineSystem,
    state: TrainingState,
    batch: Samples,
    generator: torch.Generator,
    tube_weight: float | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Loss of one batch and live statistics (violation fractions of this batch), from the
    objective the config names (tubeplan.certify.learning.objectives)."""
    lam_train = training_rate(config)
    terms = sample_terms(system, state.metric, state.controller, batch.x, batch.x_ref, batch.u_ref, batch.w, lam_train)
    c3, c4 = ccm_matrices(system, state.metric, batch.x, lam_train)
    c4_penalty = (
        c4.flatten(-2).norm(dim=-1).sum(dim=-1).mean()
        if not state.metric.structure.c4_by_construction
        else torch.zeros(())
    )
    parts = BatchTerms(
        config,
        system,
        state,
        batch,
        terms,
        c3,
        c4_penalty,
        system.output(config.outputs, config.output_weights),
        generator,
        config.tube_weight if tube_weight is None else tube_weight,
        lam_train,
    )
    loss, stats, c1_max = objective_for(config).loss(parts)
    if c1_max is None:
        return loss, stats
    stats["c1_viol"] = float((c1_max > 0).float().mean())
    stats["c3_viol"] = float((largest_eigenvalues(c3.detach()) >= 0).float().mean())
    stats["loss"] = float(loss.detach())
    return loss, stats


def _starting_log_mu(config: TrainConfig, system: ControlAffineSystem, state: TrainingState) -> torch.Tensor:
    """log of the 99th percentile of the finite mu_i of the starting networks on a draw of their own."""
    probe = draw_samples(
        system,
        4096,
        np.random.default_rng([config.seed, 104729]),
        config.error_box,
        config.sigma,
        dtype=torch.float32,
        clip_to_domain=config.clip_to_domain,
    )
    terms = sample_terms(
        system,
        state.metric,
        state.controller,
        probe.x,
        probe.x_ref,
        probe.u_ref,
        probe.w,
        config.lam + config.lam_margin,
    )
    _, mu = mu_requirement(
        SampleTerms(
            *(t.detach() for t in (terms.u, terms.K, terms.A, terms.B, terms.Bw, terms.W, terms.M, terms.Wdot, terms.Q))
        )
    )
    finite = mu[torch.isfinite(mu)]
    return torch.log(torch.quantile(finite, 0.99)) if finite.numel() else torch.tensor(0.0)


def violating(config: TrainConfig, system: ControlAffineSystem, state: TrainingState, samples: Samples) -> torch.Tensor:
    """Boolean mask of samples where the objective's first condition (C1 with mu = 1, or its
    stand-in) or C3 fails, with the margin."""
    objective = objective_for(config)
    masks = []
    for start in range(0, len(samples), 4096):
        part = samples.subset(slice(start, start + 4096))
        lam = training_rate(config)
        terms = sample_terms(system, state.metric, state.controller, part.x, part.x_ref, part.u_ref, part.w, lam)
        c3, _ = ccm_matrices(system, state.metric, part.x, lam)
        with torch.no_grad():
            first = objective.first_condition(config, system, state, part, terms, lam)
            bad = (first > -config.margin) | (largest_eigenvalues(c3) > -config.margin)
        masks.append(bad)
    return torch.cat(masks)


def _teacher_with_scale(config: TrainConfig, system: ControlAffineSystem, teacher, samples: Samples):
    """The teacher and the factor c that lifts its metric to lambda_min(c W) >= 2 w_lb on the
    training states (the tube is invariant under W -> c W; the network's W is >= w_lb I)."""
    if teacher is None or getattr(teacher, "gain", None) is None:
        raise ValueError(
            f"the distill objective needs a teacher with an explicit gain (an RCCM-P model), got {config.teacher!r}"
        )
    if teacher.system.name != system.name:
        raise ValueError(f"{config.teacher}: a model of {teacher.system.name}, not {system.name}")
    with torch.no_grad():
        smallest = float(torch.linalg.eigvalsh(teacher.W(samples.x[:20_000].double()))[..., 0].min())
    return teacher, max(1.0, 2.0 * config.w_lb / smallest)


def learning_rate(config: TrainConfig, epoch: int) -> float:
    """The rate of one epoch: a function of the epoch alone, so that resuming repeats it."""
    if config.lr_schedule == "constant" or config.epochs <= 1:
        return config.lr
    progress = epoch / (config.epochs - 1)
    return config.lr_final + 0.5 * (config.lr - config.lr_final) * (1.0 + math.cos(math.pi * progress))


@dataclass
class _NetworksUnderTraining:
    """The current networks seen as a model, for the falsifier (rate: the training rate)."""

    system: ControlAffineSystem
    metric: DualMetric
    controller: TrackingController
    lam: float
    sigma: float
    gain = None  # the certificate uses the controller's Jacobian, as for a learned model


def _training_domain(config: TrainConfig, system: ControlAffineSystem):
    from tubeplan.certify.certification.falsifier import SampleDomain

    return SampleDomain.of_box(system, config.error_box, config.clip_to_domain, config.sigma)


def counterexamples(config: TrainConfig, system: ControlAffineSystem, state: TrainingState, seed: int) -> Samples:
    """The falsifier's end points on lambda_max(Q) for the current networks, float32."""
    from tubeplan.certify.certification.falsifier import FalsifierSettings, falsify, restart_from_worst

    # The falsifier searches in float32 and reports in float64: it gets float64 copies.
    view = _NetworksUnderTraining(
        system,
        copy.deepcopy(state.metric).double(),
        copy.deepcopy(state.controller).double(),
        training_rate(config),
        config.sigma,
    )
    tail = config.falsifier_tail_starts
    settings = FalsifierSettings(
        starts=config.falsifier_starts,
        mu_starts=tail,
        output_starts=tail,
        iters=config.falsifier_iters,
        worst_share=0.0,
        seed=seed,
    )
    objectives = ["q"] + (["mu", *(f"b:{name}" for name in config.outputs)] if tail else [])
    domain = _training_domain(config, system)
    points = falsify(view, objectives, settings, domain=domain).points()
    if tail and config.falsifier_refine:
        from tubeplan.certify.certification.verify import requirements_in_chunks

        found = requirements_in_chunks(view, points, (view.lam,), list(config.outputs))[0][view.lam]
        again = restart_from_worst(view, objectives, settings, points, found, seed + 1, domain)
        if again is not None:
            points = points.cat(again.points())
    return Samples(*(t.detach().float() for t in (points.x, points.x_ref, points.u_ref, points.w)))


def draw_training_samples(config: TrainConfig, system: ControlAffineSystem, rng: np.random.Generator) -> Samples:
    """The fixed training set: the paper's draw, the state-anchored share with x and x* swapped,
    and the face-heavy share."""
    faces = int(round(config.boundary_fraction * config.samples))
    anchored = int(round(config.state_anchored_fraction * (config.samples - faces)))
    base = draw_samples(
        system,
        config.samples - faces - anchored,
        rng,
        config.error_box,
        config.sigma,
        dtype=torch.float32,
        clip_to_domain=config.clip_to_domain,
    )
    if faces:
        drawn = _training_domain(config, system).sample(
            system, faces, rng, boundary_fraction=0.95, corner_fraction=0.05, dtype=torch.float32
        )
        base = base.cat(drawn)
    if not anchored:
        return base
    swapped = draw_samples(
        system, anchored, rng, config.error_box, config.sigma, dtype=torch.float32, clip_to_domain=config.clip_to_domain
    )
    return base.cat(Samples(swapped.x_ref, swapped.x, swapped.u_ref, swapped.w))


def train(
    config: TrainConfig,
    state: TrainingState | None = None,
    on_epoch: Callable[[TrainingState], None] | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
    init=None,
    teacher=None,
    system: ControlAffineSystem | None = None,
) -> TrainingState:
    """Train for ``config.epochs`` (continuing from ``state.epoch`` when resuming).

    ``init``: a model whose networks (same sizes) start a new training (the model that
    ``config.init_from`` names; the caller reads the file); ``teacher``: the model the distill
    objective fits (``config.teacher``); ``system``: see ``TrainConfig.build_system``. ``on_epoch`` is called after each
    epoch (the CLI writes a checkpoint there) and ``progress`` after each batch with the live
    statistics.  Deterministic for a seed.
    """
    system = config.build_system(system)
    if state is None:
        if config.init_from and init is None:
            # the core reads no file: a config that names a start without the model given would
            # silently train from random networks
            raise ValueError(
                f"init_from {config.init_from!r}: pass the model it names as init "
                "(certify.model_file.load_fit_inputs reads it)"
            )
        if not config.train_controller and init is None and not config.linear_start:
            raise ValueError(
                "train_controller false holds the controller training starts from: name it with "
                "init_from (or linear_start); a random controller would be certified as it is"
            )
        state = build_state(config, system)
        if config.linear_start:
            mu_trained = config.train_mu and config.objective == "eigen"
            pair = linear_start(system, training_rate(config), config.w_lb, mu_trained)
            apply_linear_start(pair, state.metric, state.controller, error_half_widths(system, config.error_box))
            if mu_trained:
                with torch.no_grad():
                    state.log_mu.copy_(_starting_log_mu(config, system, state))
        if init is not None:
            if init.system.name != system.name:
                raise ValueError(f"{config.init_from or 'init'}: a model of {init.system.name}, not {system.name}")
            state.metric.load_state_dict({k: v.float() for k, v in init.metric.state_dict().items()})
            state.controller.load_state_dict({k: v.float() for k, v in init.controller.state_dict().items()})
            if config.train_mu and config.objective == "eigen":
                with torch.no_grad():
                    state.log_mu.copy_(_starting_log_mu(config, system, state))
    rng = np.random.default_rng(config.seed)
    base = draw_training_samples(config, system, rng)
    if config.objective == "distill":
        state.teacher = _teacher_with_scale(config, system, teacher, base)
    generator = torch.Generator().manual_seed(config.seed)
    for epoch in range(state.epoch, config.epochs):
        # Each epoch's randomness derives from (seed, epoch), so a resumed run repeats it exactly.
        epoch_rng = np.random.default_rng([config.seed, epoch])
        if config.mining_samples and epoch > 0:
            fresh = draw_samples(
                system,
                config.mining_samples,
                epoch_rng,
                config.error_box,
                config.sigma,
                dtype=torch.float32,
                clip_to_domain=config.clip_to_domain,
            )
            bad = fresh.subset(violating(config, system, state, fresh))
            state.mined = bad if state.mined is None else state.mined.cat(bad)
        if config.falsifier_starts or config.falsifier_tail_starts:
            found = counterexamples(config, system, state, seed=config.seed * 1000 + epoch)
            state.replay = found if state.replay is None else state.replay.cat(found)
            if len(state.replay) > config.replay_size:
                state.replay = state.replay.subset(slice(len(state.replay) - config.replay_size, None))
        data = base if state.mined is None else base.cat(state.mined)
        if state.replay is not None:
            data = data.cat(state.replay)
        for group in state.optimiser.param_groups:
            group["lr"] = learning_rate(config, epoch)
        generator.manual_seed(config.seed * 1000 + epoch)
        order = torch.randperm(len(data), generator=generator)
        totals: dict[str, float] = {}
        batches = 0
        for start in range(0, len(data), config.batch_size):
            batch = data.subset(order[start : start + config.batch_size])
            warm = config.tube_warmup_epochs
            ramp = 1.0 if warm <= 0 else min(1.0, (epoch + start / len(data)) / warm)
            loss, stats = batch_loss(config, system, state, batch, generator, config.tube_weight * ramp)
            state.optimiser.zero_grad()
            loss.backward()
            state.optimiser.step()
            batches += 1
            for key, value in stats.items():
                totals[key] = totals.get(key, 0.0) + value
            if progress:
                progress(stats)
        state.epoch = epoch + 1
        state.history.append(
            {"epoch": epoch + 1, "samples": len(data), **{k: v / max(batches, 1) for k, v in totals.items()}}
        )
        if on_epoch:
            on_epoch(state)
    return state
