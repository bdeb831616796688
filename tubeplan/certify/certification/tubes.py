"""Exact tubes from fixed networks (docs/design.md section 5) and the samples they are judged on.

With the networks fixed, C1 holds at a sample iff Q < 0 and mu >= mu_i, and C2 iff
alpha >= mu and alpha >= b_i.  Rescaling the metric (M -> c M) multiplies every mu_i by c and
every b_i by 1 / c, so the best tube over a set of samples is alpha = sqrt(mu* b*) with
mu* and b* the largest requirements over the samples that are to be certified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from tubeplan.certify.certification.conditions import SampleTerms, mu_requirement, output_requirement
from tubeplan.systems.base import ControlAffineSystem


@dataclass(frozen=True)
class Samples:
    """Training or verification samples: x, x_ref (N, n), u_ref (N, m), w (N, p)."""

    x: torch.Tensor
    x_ref: torch.Tensor
    u_ref: torch.Tensor
    w: torch.Tensor

    def __len__(self) -> int:
        return self.x.shape[0]

    def subset(self, index) -> Samples:
        return Samples(self.x[index], self.x_ref[index], self.u_ref[index], self.w[index])

    def cat(self, other: Samples) -> Samples:
        return Samples(
            *(
                torch.cat([a, b])
                for a, b in zip((self.x, self.x_ref, self.u_ref, self.w), (other.x, other.x_ref, other.u_ref, other.w))
            )
        )


ErrorSet = float | dict[str, float] | str
"""The set of x - x* the certificate is claimed over: a half-width for every state, per-state
half-widths by name (unnamed states keep 1.0, the paper's), or ``"full"``: x and x* independent
in X (the half-width is X's width, with x clipped to X)."""


def error_half_widths(system: ControlAffineSystem, error_set: ErrorSet) -> np.ndarray:
    """(n,) half-widths of the box of x - x* that ``error_set`` names (see :data:`ErrorSet`)."""
    if isinstance(error_set, str):
        if error_set != "full":
            raise ValueError(f"error set {error_set!r}: expected a half-width, per-state half-widths or 'full'")
        return np.asarray(system.X.high - system.X.low, dtype=float)
    if isinstance(error_set, dict):
        half = np.ones(system.n)
        for name, value in error_set.items():
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"error set of {name!r} must be a positive half-width, got {value}")
            half[system.state_index(name)] = float(value)
        return half
    value = float(error_set)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"error box must be a positive half-width, got {value}")
    return np.full(system.n, value)


def draw_samples(
    system: ControlAffineSystem,
    count: int,
    rng: np.random.Generator,
    error_box: ErrorSet | np.ndarray = 1.0,
    sigma: float | None = None,
    dtype: torch.dtype = torch.float64,
    clip_to_domain: bool = False,
) -> Samples:
    """The paper's public-code sampling: x* uniform in X, u* uniform in U, x = x* + e with e
    uniform in [-error_box, error_box]^n, w uniform in the ball of radius sigma.

    With ``clip_to_domain`` x is uniform in the intersection of that box with X on the states
    the dynamics depend on (the certified domain, where the planner keeps the actual state),
    so no condition is demanded outside X.
    """
    sigma = system.sigma if sigma is None else sigma
    x_ref = system.X.sample(rng, count)
    u_ref = system.U.sample(rng, count)
    half = error_box if isinstance(error_box, np.ndarray) else error_half_widths(system, error_box)
    half = np.broadcast_to(np.asarray(half, dtype=float), (system.n,))
    low, high = x_ref - half, x_ref + half
    if clip_to_domain:
        states = list(system.dynamics_states)
        low[:, states] = np.maximum(low[:, states], system.X.low[states])
        high[:, states] = np.minimum(high[:, states], system.X.high[states])
    x = low + (high - low) * rng.random((count, system.n))
    direction = rng.standard_normal((count, system.p))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = sigma * rng.random((count, 1)) ** (1.0 / system.p)
    w = direction * radius
    as_tensor = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
    return Samples(as_tensor(x), as_tensor(x_ref), as_tensor(u_ref), as_tensor(w))


@dataclass(frozen=True)
class Requirements:
    """Per-sample requirements at one lambda: q_negative (N,) bool, mu (N,) (inf where Q is not
    negative definite), b (output name -> (N,)), q_max (N,) the largest eigenvalue of Q."""

    lam: float
    q_negative: np.ndarray
    mu: np.ndarray
    b: dict[str, np.ndarray]
    q_max: np.ndarray

    def __len__(self) -> int:
        return int(self.mu.shape[0])

    def subset(self, index: np.ndarray) -> Requirements:
        """The requirements of a subset of the samples (a boolean mask or indices)."""
        return Requirements(
            self.lam,
            self.q_negative[index],
            self.mu[index],
            {name: b[index] for name, b in self.b.items()},
            self.q_max[index],
        )

    @classmethod
    def concatenate(cls, parts: list[Requirements]) -> Requirements:
        """The requirements of several sample sets at one lambda, in order."""
        first = parts[0]
        return cls(
            first.lam,
            np.concatenate([p.q_negative for p in parts]),
            np.concatenate([p.mu for p in parts]),
            {name: np.concatenate([p.b[name] for p in parts]) for name in first.b},
            np.concatenate([p.q_max for p in parts]),
        )


def requirements(system: ControlAffineSystem, terms: SampleTerms, outputs: list[str], lam: float) -> Requirements:
    with torch.no_grad():
        negative, mu = mu_requirement(terms)
        q_max = torch.linalg.eigvalsh(terms.Q)[..., -1]
        b = {name: output_requirement(terms, system.output(name), lam).numpy() for name in outputs}
    return Requirements(lam, negative.numpy(), mu.numpy(), b, q_max.numpy())


def at_lambda(terms: SampleTerms, lam_old: float, lam_new: float) -> SampleTerms:
    """The same terms with Q recomputed for another contraction rate (Q is affine in lambda)."""
    Q = terms.Q + (lam_new - lam_old) * terms.M
    return SampleTerms(terms.u, terms.K, terms.A, terms.B, terms.Bw, terms.W, terms.M, terms.Wdot, Q)


@dataclass(frozen=True)
class Tube:
    """A certified tube for one output at one lambda and a violation budget.

    alpha: the gain (radius = alpha sigma); scale: the metric rescaling c that attains it;
    mu: the C1 multiplier of the rescaled metric (= alpha); c1_violation, c2_violation: the
    fractions of samples that violate C1 and C2 with these values.
    """

    output: str
    lam: float
    alpha: float
    mu: float
    scale: float
    c1_violation: float
    c2_violation: float
    q_not_negative: float

    def as_dict(self) -> dict[str, float | str]:
        return dict(self.__dict__)


def certified_tube(req: Requirements, output: str, budget: float = 0.0) -> Tube:
    """Smallest alpha certified on all but a fraction ``budget`` of the samples for each of C1
    and C2 (budget 0: on every sample; infinite when some Q is not negative definite)."""
    mu_star = float(np.quantile(req.mu, 1.0 - budget, method="higher")) if budget > 0 else float(np.max(req.mu))
    b = req.b[output]
    b_star = float(np.quantile(b, 1.0 - budget, method="higher")) if budget > 0 else float(np.max(b))
    if not np.isfinite(mu_star):
        alpha, scale = float("inf"), float("nan")
    else:
        alpha = float(np.sqrt(mu_star * b_star))
        scale = float(np.sqrt(b_star / mu_star)) if mu_star > 0 else float("inf")
    # Where more than the budget of samples has Q not negative definite, nothing is certified.
    c1_violation = float(np.mean(req.mu > mu_star)) if np.isfinite(mu_star) else float(np.mean(~req.q_negative))
    return Tube(
        output=output,
        lam=req.lam,
        alpha=alpha,
        mu=alpha,
        scale=scale,
        c1_violation=c1_violation,
        c2_violation=float(np.mean(b > b_star)),
        q_not_negative=float(np.mean(~req.q_negative)),
    )


def reads_the_reference(model, clipped: bool) -> bool:
    """Whether the tubes of every state (positions included) must fit the error set: yes for a
    controller that reads x - x* (learned); no for a gain of x alone (RCCM-P) whose samples span
    X, where the conditions do not depend on x* at all."""
    return not (model.gain is not None and clipped)


def recorded_consistent_sigma(model) -> dict[str, object]:
    """:func:`consistent_sigma` of a model's recorded tubes against its recorded error set, the
    figure its verification records (recomputed: the planner's gate compares the two)."""
    config = model.record.config
    clipped = bool(config.get("clip_to_domain", False))
    return consistent_sigma(
        model.system,
        {name: row.alpha for name, row in model.tubes.items()},
        error_half_widths(model.system, config.get("error_box", 1.0)),
        clipped,
        model.sigma,
        error_states=tuple(range(model.system.n)) if reads_the_reference(model, clipped) else None,
    )


def consistent_sigma(
    system: ControlAffineSystem,
    alphas: dict[str, float],
    error_box: ErrorSet | np.ndarray,
    clipped: bool,
    sigma: float,
    keep: float = 0.25,
    error_states: tuple[int, ...] | None = None,
) -> dict[str, object]:
    """sigma_c: the largest disturbance bound (at most the certified ``sigma``) at which the
    certificate is self-consistent for tube gains ``alphas`` (radius = alpha sigma):

    (a) every dynamics state's tube (and that of every state in ``error_states``: a learned
        controller reads x - x* in all states, positions included) lies inside the sampled error
        set (the box of half-widths ``error_box``, or all of X on a state whose box spans X when
        samples were clipped to X);
    (b) X shrunk by the state tubes leaves the nominal ``keep`` of each dynamics state's half-width;
    (c) U shrunk by the input tube leaves the nominal ``keep`` of U's (smallest) half-width.

    Returns sigma_c, the binding limit, the limit of each condition per state, and the nominal's
    envelope (half-width left inside X per dynamics state) at sigma_c and at ``sigma``."""
    limits: dict[str, float] = {}
    width = system.X.high - system.X.low
    half = 0.5 * width
    error = error_box if isinstance(error_box, np.ndarray) else error_half_widths(system, error_box)
    for i in system.dynamics_states:
        name = system.state_names[i]
        alpha = float(alphas.get(name, np.inf))
        if alpha <= 0:
            continue
        spans = clipped and error[i] >= width[i]
        limits[f"{name}: tube inside the error set"] = np.inf if spans else float(error[i]) / alpha
        limits[f"{name}: nominal keeps {keep:.0%} of X"] = (1 - keep) * half[i] / alpha
    for i in error_states or ():
        name = system.state_names[i]
        alpha = float(alphas.get(name, np.inf))
        if i in system.dynamics_states or alpha <= 0:
            continue
        limits[f"{name}: tube inside the error set"] = float(error[i]) / alpha
    u_alpha = float(alphas.get("input", np.inf))
    if u_alpha > 0:
        limits[f"input: nominal keeps {keep:.0%} of U"] = (1 - keep) * float(np.min(system.U.half_width)) / u_alpha
    binding = min(limits, key=lambda k: limits[k]) if limits else None
    sigma_c = float(min([sigma, *limits.values()]))

    def envelope(at: float) -> dict[str, float]:
        return {
            system.state_names[i]: float(half[i] - float(alphas.get(system.state_names[i], np.inf)) * at)
            for i in system.dynamics_states
        }

    return {
        "sigma_c": sigma_c,
        "binding": binding if binding is not None and limits[binding] < sigma else "the certified sigma",
        "limits": {k: float(v) for k, v in limits.items()},
        "envelope_at_sigma_c": envelope(sigma_c),
        "envelope_at_sigma": envelope(sigma),
        "keep": keep,
    }


def exact_tube_fixed_metric(req: Requirements, output: str) -> float:
    """The smallest alpha with the metric as trained (no rescaling): C1 needs mu >= max mu_i and
    C2 needs alpha >= mu and alpha >= max b_i, so alpha = max(max mu_i, max b_i)."""
    return float(max(np.max(req.mu), np.max(req.b[output])))


def gradient_refinement(
    terms: SampleTerms,
    output,
    lam: float,
    steps: int = 3000,
    lr: float = 0.02,
    weight: float = 100.0,
    projections: int = 32,
    seed: int = 0,
) -> dict[str, float]:
    """The paper's refinement: with the networks fixed, minimise alpha + weight * (L_PD(-C1) +
    L_PD(C2)) over positive alpha and mu by Adam (random-projection penalties as in eq. 16,
    plus the exact eigenvalue hinges so that the optimum is the feasible one).  Returns the
    final alpha and mu; compare with :func:`exact_tube_fixed_metric`."""
    from tubeplan.certify.certification.conditions import c1_matrix, c2_matrix

    generator = torch.Generator().manual_seed(seed)
    log_alpha = torch.nn.Parameter(torch.tensor(0.0, dtype=terms.M.dtype))
    log_mu = torch.nn.Parameter(torch.tensor(0.0, dtype=terms.M.dtype))
    optimiser = torch.optim.Adam([log_alpha, log_mu], lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, steps)
    fixed = SampleTerms(
        *(t.detach() for t in (terms.u, terms.K, terms.A, terms.B, terms.Bw, terms.W, terms.M, terms.Wdot, terms.Q))
    )
    for _ in range(steps):
        alpha, mu = log_alpha.exp(), log_mu.exp()
        c1 = c1_matrix(fixed, mu)
        c2 = c2_matrix(fixed, output, lam, alpha, mu)
        eta = torch.randn(c1.shape[0], projections, c1.shape[-1], generator=generator, dtype=c1.dtype)
        eta = eta / eta.norm(dim=-1, keepdim=True)
        l_pd = (
            torch.relu(torch.einsum("bki,bij,bkj->bk", eta, c1, eta)).mean()
            + torch.relu(-torch.einsum("bki,bij,bkj->bk", eta, c2, eta)).mean()
        )
        hinge = (
            torch.relu(torch.linalg.eigvalsh(c1)[..., -1]).max() + torch.relu(-torch.linalg.eigvalsh(c2)[..., 0]).max()
        )
        loss = alpha + weight * (l_pd + hinge)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
    return {"alpha": float(log_alpha.detach().exp()), "mu": float(log_mu.detach().exp())}
