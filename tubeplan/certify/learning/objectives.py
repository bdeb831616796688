"""Training objectives behind one interface, chosen by name from the training config.

Each objective turns the closed-loop terms of one batch into a loss and live statistics
(:meth:`Objective.loss`), and says which condition a sample violates for mining
(:meth:`Objective.first_condition`, the largest eigenvalue of the condition that must be
negative). ``objective_for(config)`` picks the NN-CCM objective for ``method: nnccm`` and
otherwise the one ``config.objective`` names:

- ``paper``: eq. 16 of the paper, random-projection penalties with trainable alpha and mu;
- ``eigen``: eigenvalue hinges on C1 and C3 with mu fixed (or trained) and a smooth maximum of b_i;
- ``tail``: the certified tube itself, sqrt(CVaR(mu_i) CVaR(b_i)), with Q hinged;
- ``distill``: fit the metric and gain of an RCCM-P teacher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import torch

from tubeplan.certify.certification.conditions import (
    SampleTerms,
    c1_matrix,
    c2_matrix,
    output_requirement,
    sample_terms,
    schur_mu,
)
from tubeplan.certify.certification.tubes import Samples
from tubeplan.systems.base import ControlAffineSystem, OutputMap

if TYPE_CHECKING:
    from tubeplan.certify.learning.trainer import TrainConfig, TrainingState


@dataclass(frozen=True)
class BatchTerms:
    """What every objective reads for one batch: the config, the system, the training state, the
    batch, its closed-loop terms at the training rate, C3 (N, k, k), the penalty of C4 (zero
    where it holds by construction), the stacked training output, the random generator of the
    projections and the current tube weight."""

    config: TrainConfig
    system: ControlAffineSystem
    state: TrainingState
    batch: Samples
    terms: SampleTerms
    c3: torch.Tensor
    c4_penalty: torch.Tensor
    output: OutputMap
    generator: torch.Generator
    tube_weight: float
    lam_train: float


class Objective(Protocol):
    name: str

    def loss(self, b: BatchTerms) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        """(loss, statistics, lambda_max of the first condition per sample (N,), detached); the
        last is None when the statistics are already complete (no C1 violation to report)."""
        ...

    def first_condition(
        self,
        config: TrainConfig,
        system: ControlAffineSystem,
        state: TrainingState,
        part: Samples,
        terms: SampleTerms,
        lam: float,
    ) -> torch.Tensor:
        """(N,) the largest eigenvalue of the first condition (C1 or its stand-in) on ``part``."""
        ...


def largest_eigenvalues(matrix: torch.Tensor) -> torch.Tensor:
    """lambda_max of symmetric (N, k, k) -> (N,), in float64: float32 eigh fails to converge on
    the ill-conditioned matrices that large gains produce. Non-finite input is a clear error."""
    if not torch.isfinite(matrix).all():
        raise RuntimeError("training diverged: non-finite entries in the condition matrices")
    return torch.linalg.eigvalsh(matrix.double())[..., -1].to(matrix.dtype)


def power_mean(values: torch.Tensor, power: float) -> torch.Tensor:
    """(mean values^p)^(1/p) of positive (N,) values, a smooth maximum; scaled by the (constant)
    largest value so that values^p cannot overflow float32."""
    scale = values.detach().max()
    return scale * (values / scale).pow(power).mean().pow(1.0 / power)


def upper_tail_mean(values: torch.Tensor, fraction: float) -> torch.Tensor:
    """Mean of the largest ceil(fraction N) of (N,) values (their conditional value at risk)."""
    count = max(1, math.ceil(fraction * values.shape[0]))
    return values.topk(min(count, values.shape[0])).values.mean()


def l_pd(matrix: torch.Tensor, generator: torch.Generator, count: int) -> torch.Tensor:
    """The paper's L_PD: mean over random unit vectors of max(0, -eta^T X eta), per sample."""
    eta = torch.randn(matrix.shape[0], count, matrix.shape[-1], generator=generator, dtype=matrix.dtype)
    eta = eta / eta.norm(dim=-1, keepdim=True)
    quad = torch.einsum("bki,bij,bkj->bk", eta, matrix, eta)
    return torch.relu(-quad).mean(dim=-1)


def _c1_with_trained_or_unit_mu(config: TrainConfig, state: TrainingState, terms: SampleTerms) -> torch.Tensor:
    mu = state.log_mu.exp() if config.train_mu else 1.0
    return largest_eigenvalues(c1_matrix(terms, mu))


class CCMObjective:
    """NN-CCM (C3M-style): Acl^T M + M Acl + Mdot + 2 lambda M < 0 along the undisturbed closed
    loop, C3, C4 and W <= w_ub I."""

    name = "ccm"

    def loss(self, b: BatchTerms) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        config, state, batch = b.config, b.state, b.batch
        ccm_terms = sample_terms(
            b.system,
            state.metric,
            state.controller,
            batch.x,
            batch.x_ref,
            batch.u_ref,
            torch.zeros_like(batch.w),
            b.lam_train,
        )
        ccm_max = largest_eigenvalues(ccm_terms.Q + b.lam_train * ccm_terms.M)
        c3_max = largest_eigenvalues(b.c3)
        w_max = largest_eigenvalues(ccm_terms.W)
        loss = (
            torch.relu(ccm_max + config.margin).mean()
            + torch.relu(c3_max + config.margin).mean()
            + b.c4_penalty
            + torch.relu(w_max - config.w_ub).mean()
        )
        stats = {
            "ccm_viol": float((ccm_max.detach() > 0).float().mean()),
            "w_max": float(w_max.detach().max()),
            "c3_viol": float((c3_max.detach() >= 0).float().mean()),
            "loss": float(loss.detach()),
        }
        return loss, stats, None

    def first_condition(self, config, system, state, part, terms, lam) -> torch.Tensor:
        zero_w = sample_terms(
            system, state.metric, state.controller, part.x, part.x_ref, part.u_ref, torch.zeros_like(part.w), lam
        )
        return largest_eigenvalues(zero_w.Q + lam * zero_w.M)


class PaperObjective:
    """Eq. 16: L_PD(-C1) + L_PD(C2) + L_PD(-C3) + ||C4|| + alpha, alpha and mu trainable."""

    name = "paper"

    def loss(self, b: BatchTerms) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        config, state, terms = b.config, b.state, b.terms
        alpha, mu = state.log_alpha.exp(), state.log_mu.exp()
        c1 = c1_matrix(terms, mu)
        c2 = c2_matrix(terms, b.output, config.lam, alpha, mu)
        loss = (
            (
                l_pd(-c1, b.generator, config.projections)
                + l_pd(c2, b.generator, config.projections)
                + l_pd(-b.c3, b.generator, config.projections)
            ).mean()
            + b.c4_penalty
            + alpha
        )
        c1_max = largest_eigenvalues(c1.detach())
        requirement = output_requirement(terms, b.output, config.lam).detach()
        stats = {"c2_viol": float(((requirement > alpha.detach()) | (alpha.detach() < mu.detach())).float().mean())}
        return loss, stats, c1_max

    def first_condition(self, config, system, state, part, terms, lam) -> torch.Tensor:
        return _c1_with_trained_or_unit_mu(config, state, terms)


class EigenObjective:
    """Hinges relu(lambda_max(C1) + margin) and relu(lambda_max(C3) + margin) with mu = 1 (or
    trained), plus the tube weight times mu times a smooth maximum of b_i."""

    name = "eigen"

    def loss(self, b: BatchTerms) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        config, state, terms = b.config, b.state, b.terms
        mu: torch.Tensor | float = state.log_mu.exp() if config.train_mu else 1.0
        c1_max = largest_eigenvalues(c1_matrix(terms, mu))
        c3_max = largest_eigenvalues(b.c3)
        requirement = output_requirement(terms, b.output, config.lam)  # the tube is judged at lam itself
        soft_max_b = power_mean(requirement, config.tube_power)
        loss = (
            torch.relu(c1_max + config.margin).mean()
            + config.c3_weight * torch.relu(c3_max + config.margin).mean()
            + b.c4_penalty
            + b.tube_weight * mu * soft_max_b
        )
        mu_value = float(mu.detach()) if isinstance(mu, torch.Tensor) else mu
        stats = {"tube": math.sqrt(mu_value * float(requirement.detach().max()))}
        if config.train_mu:
            stats["mu"] = mu_value
        return loss, stats, c1_max.detach()

    def first_condition(self, config, system, state, part, terms, lam) -> torch.Tensor:
        return _c1_with_trained_or_unit_mu(config, state, terms)


class TailObjective:
    """sqrt(CVaR(mu_i) CVaR(b_i)) over the top ``tail_fraction`` of the batch where Q is safely
    negative definite, with relu(lambda_max(Q) + margin) weighted by ``q_weight`` elsewhere."""

    name = "tail"

    def loss(self, b: BatchTerms) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        config, terms = b.config, b.terms
        q_max = largest_eigenvalues(terms.Q)
        c3_max = largest_eigenvalues(b.c3)
        usable = q_max.detach() < -config.margin
        mu_i = schur_mu(terms, usable)
        requirement = output_requirement(terms, b.output, b.lam_train)
        tube = (
            torch.sqrt(
                upper_tail_mean(mu_i[usable], config.tail_fraction) * upper_tail_mean(requirement, config.tail_fraction)
            )
            if usable.any()
            else torch.zeros(())
        )
        loss = (
            config.q_weight * torch.relu(q_max + config.margin).mean()
            + config.c3_weight * torch.relu(c3_max + config.margin).mean()
            + b.c4_penalty
            + b.tube_weight * tube
        )
        return loss, {"tube": float(tube.detach())}, q_max.detach()  # C1 fails for every mu where Q is not ND

    def first_condition(self, config, system, state, part, terms, lam) -> torch.Tensor:
        return largest_eigenvalues(terms.Q)


class DistillObjective:
    """Fit the teacher's metric (in its own geometry, ||W_t^-1/2 W W_t^-1/2 - I||^2 / n) and its
    gain K(x) = Y W^-1 (relative squared error)."""

    name = "distill"

    def loss(self, b: BatchTerms) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        state, terms = b.state, b.terms
        if state.teacher is None:
            raise ValueError("the distill objective needs a teacher model (config.teacher)")
        teacher, scale = state.teacher
        with torch.no_grad():
            x64 = b.batch.x.double()
            W_target = scale * teacher.W(x64)
            values, vectors = torch.linalg.eigh(W_target)
            # W^-1/2 of the teacher: the metric's own geometry, where its small directions (which
            # set M = W^-1, hence Q) count as much as the large ones
            root_inverse = ((vectors * values.rsqrt().unsqueeze(-2)) @ vectors.transpose(-1, -2)).to(terms.W.dtype)
            K_target = teacher.gain(x64).to(terms.K.dtype)
        eye = torch.eye(b.system.n, dtype=terms.W.dtype)
        w_error = (root_inverse @ terms.W @ root_inverse - eye).square().sum((-1, -2)) / b.system.n
        k_error = (terms.K - K_target).square().sum((-1, -2)) / (1.0 + K_target.square().sum((-1, -2)))
        loss = w_error.mean() + k_error.mean() + b.c4_penalty
        stats = {"w_fit": float(w_error.detach().mean()), "k_fit": float(k_error.detach().mean())}
        return loss, stats, largest_eigenvalues(terms.Q.detach())

    def first_condition(self, config, system, state, part, terms, lam) -> torch.Tensor:
        return largest_eigenvalues(terms.Q)


OBJECTIVES: dict[str, Objective] = {
    o.name: o for o in (PaperObjective(), EigenObjective(), TailObjective(), DistillObjective())
}


def objective_for(config: TrainConfig) -> Objective:
    """The objective a training config names (NN-CCM for ``method: nnccm``)."""
    if config.method == "nnccm":
        return CCMObjective()
    try:
        return OBJECTIVES[config.objective]
    except KeyError:
        raise ValueError(f"unknown objective {config.objective!r}; known: {', '.join(OBJECTIVES)}") from None
