"""A gradient falsifier for the certificate: projected ascent over the certified sample domain.

Random sampling under-weights the sets where the conditions fail (thin slivers at the faces of
X with large errors x - x*), and a user's trajectory does not have to avoid them.  The
falsifier searches for the worst points directly, as adversarial-example (PGD) attacks on
learned Lyapunov functions do: from many starts it climbs, by signed (or Adam) gradient steps
with a geometric step decay, one of

    ``q``           lambda_max(Q)       (Q must be negative definite for C1 to hold at all)
    ``mu``          log mu_i             where Q < 0 (the C1 requirement of the tube)
    ``b:<output>``  log b_i              (the C2 requirement of an output's tube)

and projects every iterate back onto the domain: x* in X, u* in U, x in (x* + box) (intersected
with X on the dynamics states when the model was certified on X), ||w|| <= sigma.  The best
point of each start is returned with its value.  Everything is float64 and deterministic
under a seed.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import torch
from torch.func import jacrev, vmap

from tubeplan.certify.certification.conditions import mu_requirement, sample_terms
from tubeplan.certify.certification.tubes import ErrorSet, Requirements, Samples, draw_samples, error_half_widths
from tubeplan.systems.base import ControlAffineSystem


@dataclass(frozen=True)
class SampleDomain:
    """The set the certificate is claimed on, as boxes: x* in [x_low, x_high], u* in [u_low,
    u_high], x - x* in [-error, error] with x also inside [x_low, x_high] on ``clipped`` states,
    and ||w||_2 <= sigma.  Arrays are (n,) or (m,)."""

    x_low: np.ndarray
    x_high: np.ndarray
    error: np.ndarray
    clipped: tuple[int, ...]
    u_low: np.ndarray
    u_high: np.ndarray
    sigma: float

    @classmethod
    def of_box(
        cls, system: ControlAffineSystem, error_box: ErrorSet, clip_to_domain: bool, sigma: float
    ) -> SampleDomain:
        """The system's X (the certified domain), U, the error set ``error_box`` (a half-width in
        every state, per-state half-widths or ``"full"``; x also inside X on the dynamics states
        when ``clip_to_domain``) and the ball of ``sigma``."""
        error = error_half_widths(system, error_box)
        clipped = tuple(system.dynamics_states) if clip_to_domain else ()
        return cls(
            system.X.low.copy(),
            system.X.high.copy(),
            error,
            clipped,
            system.U.low.copy(),
            system.U.high.copy(),
            float(sigma),
        )

    @classmethod
    def of_model(cls, model) -> SampleDomain:
        """The domain a model was trained and verified on (its config's error box and clipping)."""
        config = model.record.config
        return cls.of_box(
            model.system, config.get("error_box", 1.0), bool(config.get("clip_to_domain", False)), model.sigma
        )

    def x_bounds(self, x_ref: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per sample the interval x may take around x_ref (N, n) -> (N, n), (N, n)."""
        error = torch.as_tensor(self.error, dtype=x_ref.dtype)
        low, high = x_ref - error, x_ref + error
        if self.clipped:
            index = list(self.clipped)
            low[:, index] = torch.maximum(low[:, index], torch.as_tensor(self.x_low[index], dtype=x_ref.dtype))
            high[:, index] = torch.minimum(high[:, index], torch.as_tensor(self.x_high[index], dtype=x_ref.dtype))
        return low, high

    def project(self, samples: Samples) -> Samples:
        """The nearest point of the domain, coordinate block by block (x* and u* onto their
        boxes, then x onto its box around the projected x*, w onto the ball)."""
        dtype = samples.x.dtype
        x_ref = samples.x_ref.clamp(torch.as_tensor(self.x_low, dtype=dtype), torch.as_tensor(self.x_high, dtype=dtype))
        u_ref = samples.u_ref.clamp(torch.as_tensor(self.u_low, dtype=dtype), torch.as_tensor(self.u_high, dtype=dtype))
        low, high = self.x_bounds(x_ref)
        x = torch.maximum(torch.minimum(samples.x, high), low)
        norm = samples.w.norm(dim=-1, keepdim=True)
        w = samples.w * torch.clamp(self.sigma / torch.clamp(norm, min=1e-300), max=1.0)
        return Samples(x, x_ref, u_ref, w)

    def widths(self, dtype: torch.dtype = torch.float64) -> Samples:
        """The extent of each coordinate, used to scale the steps: (1, n), (1, n), (1, m), (1, p)."""
        x_width = np.minimum(2 * self.error, self.x_high - self.x_low)
        as_row = lambda a: torch.as_tensor(np.asarray(a, dtype=float)[None], dtype=dtype)  # noqa: E731
        return Samples(
            as_row(x_width),
            as_row(self.x_high - self.x_low),
            as_row(self.u_high - self.u_low),
            as_row([2 * self.sigma]),
        )

    @staticmethod
    def split(count: int, boundary_fraction: float = 0.25, corner_fraction: float = 0.05) -> tuple[int, int, int]:
        """How :meth:`sample` divides ``count``: (uniform, face-heavy, corner) samples, in that order."""
        corners = min(count, int(round(corner_fraction * count))) if boundary_fraction > 0 else 0
        faces = min(count - corners, int(round(boundary_fraction * count)))
        return count - faces - corners, faces, corners

    def sample(
        self,
        system: ControlAffineSystem,
        count: int,
        rng: np.random.Generator,
        boundary_fraction: float = 0.25,
        corner_fraction: float = 0.05,
        face_probability: float = 0.5,
        dtype: torch.dtype = torch.float64,
    ) -> Samples:
        """``count`` samples: uniform ones (the paper's draw, as :func:`draw_samples`), and a
        ``boundary_fraction`` share with each coordinate of x (within its interval around x*),
        x* and u* moved onto a face with probability ``face_probability`` and w on the sphere
        ||w|| = sigma, and a ``corner_fraction`` share (none when ``boundary_fraction`` is 0)
        with every such coordinate on a face, in that order (see :meth:`split`).
        Uniform sampling puts almost no mass on those faces, where the failures live."""
        uniform, faces, corners = self.split(count, boundary_fraction, corner_fraction)
        base = draw_samples(system, count, rng, self.error, self.sigma, dtype=dtype, clip_to_domain=bool(self.clipped))
        if faces + corners == 0:
            return base
        special = base.subset(slice(uniform, count))
        k = faces + corners
        probability = np.where(np.arange(k) < faces, face_probability, 1.0)[:, None]

        def onto_faces(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
            moved = rng.random(values.shape) < probability
            side = rng.random(values.shape) < 0.5
            return np.where(moved, np.where(side, high, low), values)

        x_ref = onto_faces(special.x_ref.numpy(), self.x_low, self.x_high)
        u_ref = onto_faces(special.u_ref.numpy(), self.u_low, self.u_high)
        x_ref_t = torch.as_tensor(x_ref, dtype=dtype)
        low, high = (b.numpy() for b in self.x_bounds(x_ref_t))
        x = np.clip(special.x.numpy(), low, high)  # x* moved: keep x inside its box first
        x = onto_faces(x, low, high)
        w = special.w.numpy()
        w = self.sigma * w / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-300)
        special = Samples(
            torch.as_tensor(x, dtype=dtype),
            x_ref_t,
            torch.as_tensor(u_ref, dtype=dtype),
            torch.as_tensor(w, dtype=dtype),
        )
        return base.subset(slice(0, uniform)).cat(special)


@dataclass(frozen=True)
class FalsifierSettings:
    """How hard the falsifier searches.

    starts: starts for the ``q`` objective (whether Q is negative definite everywhere decides
    whether there is a tube at all); mu_starts: for ``mu``; output_starts: for each
    ``b:<output>`` objective (b_i depends on x and x* only, a smaller space); iters: ascent steps; step, final_step: the
    first and last step as a fraction of each coordinate's extent (geometric decay);
    method: ``sign`` (signed gradient, as PGD) or ``adam``; worst_share: the share of starts
    taken from the worst points of a random pool rather than drawn afresh.
    """

    starts: int = 10_000
    mu_starts: int = 2_500
    output_starts: int = 1_000
    iters: int = 50
    step: float = 0.05
    final_step: float = 0.002
    method: str = "sign"
    worst_share: float = 0.25
    boundary_fraction: float = 0.25
    chunk: int = 2048
    seed: int = 0
    search_dtype: str = "float32"
    """Precision of the ascent (float32 is about twice as fast); the end points are always
    re-evaluated in float64, and those values are the ones reported and certified against."""
    refine_rounds: int = 1
    """Rounds of the mu and b climbs restarted from the worst points found so far (the samples
    and every earlier end point, those of the lambda_max(Q) climb included) before the tube is
    read. mu_i grows without bound as lambda_max(Q) approaches 0 from below, and the Q climb
    ends nearer that edge than the mu climb's own starts, so one round of restarts from there
    finds larger mu_i (measured on a PVTOL model: 0.130 -> 0.149, the tube up by 7%); 0 turns it
    off (:func:`tubeplan.certify.certification.verify.verify` reads it)."""

    def __post_init__(self) -> None:
        if self.method not in ("sign", "adam"):
            raise ValueError(f"falsifier method must be 'sign' or 'adam', got {self.method!r}")
        if self.search_dtype not in ("float32", "float64"):
            raise ValueError(f"falsifier search_dtype must be float32 or float64, got {self.search_dtype!r}")
        if self.starts < 1 or self.mu_starts < 0 or self.output_starts < 0 or self.iters < 0:
            raise ValueError("falsifier starts must be >= 1 and iters >= 0")
        if self.refine_rounds < 0:
            raise ValueError("falsifier refine_rounds must be >= 0")
        if not (0 < self.final_step <= self.step):
            raise ValueError("falsifier steps must satisfy 0 < final_step <= step")

    @classmethod
    def quick(cls, seed: int = 0) -> FalsifierSettings:
        """A short look (a few seconds for PVTOL)."""
        return cls(starts=512, mu_starts=256, output_starts=64, iters=25, seed=seed)

    @classmethod
    def scaled(cls, starts: int, iters: int = 50, seed: int = 0) -> FalsifierSettings:
        """``starts`` on lambda_max(Q), a quarter of them on mu and a tenth on each output."""
        return cls(
            starts=starts, mu_starts=max(1, starts // 4), output_starts=max(1, starts // 10), iters=iters, seed=seed
        )

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FalsifierSettings:
        return cls(**{"refine_rounds": 0, **data})  # a record from before refine_rounds had none


def _point(samples: Samples, index: int, system: ControlAffineSystem) -> dict[str, Any]:
    """One sample as named plain data."""
    return {
        "x": dict(zip(system.state_names, samples.x[index].tolist())),
        "x_ref": dict(zip(system.state_names, samples.x_ref[index].tolist())),
        "u_ref": dict(zip(system.input_names, samples.u_ref[index].tolist())),
        "w": samples.w[index].tolist(),
    }


@dataclass(frozen=True)
class ObjectiveSearch:
    """The ascent on one objective: per start, the best value and point, (S,) and Samples of S;
    ``q_max`` the largest eigenvalue of Q at those points (S,)."""

    objective: str
    values: np.ndarray
    points: Samples
    q_max: np.ndarray
    start_values: np.ndarray

    @property
    def q_failures(self) -> int:
        """Starts whose best point has Q not negative definite."""
        return int(np.sum(self.q_max >= 0))

    @property
    def worst_index(self) -> int:
        return int(np.argmax(self.values))

    def summary(self, system: ControlAffineSystem) -> dict[str, Any]:
        i = self.worst_index
        return {
            "objective": self.objective,
            "starts": int(len(self.values)),
            "worst_value": float(self.values[i]),
            "median_start_value": float(np.median(self.start_values)),
            "median_end_value": float(np.median(self.values)),
            "q_failures": self.q_failures,
            "worst_point": _point(self.points, i, system),
        }


@dataclass(frozen=True)
class FalsifierResult:
    """Every objective's search, the settings and the time."""

    settings: FalsifierSettings
    searches: dict[str, ObjectiveSearch]
    seconds: float
    system: ControlAffineSystem = field(repr=False)

    def points(self) -> Samples:
        """All best points of all objectives, concatenated."""
        parts = [s.points for s in self.searches.values()]
        out = parts[0]
        for part in parts[1:]:
            out = out.cat(part)
        return out

    @property
    def q_failures(self) -> int:
        return sum(s.q_failures for s in self.searches.values())

    @property
    def worst_q(self) -> tuple[float, dict[str, Any]]:
        """The largest lambda_max(Q) found by any search and where."""
        best_value, best_point = -np.inf, {}
        for search in self.searches.values():
            i = int(np.argmax(search.q_max))
            if search.q_max[i] > best_value:
                best_value, best_point = float(search.q_max[i]), _point(search.points, i, self.system)
        return best_value, best_point

    def as_dict(self) -> dict[str, Any]:
        value, point = self.worst_q
        return {
            "settings": self.settings.as_dict(),
            "seconds": self.seconds,
            "points": int(sum(len(s.values) for s in self.searches.values())),
            "q_failures": self.q_failures,
            "worst_q_eigenvalue": value,
            "worst_q_point": point,
            "objectives": {name: s.summary(self.system) for name, s in self.searches.items()},
        }


def _output_quantity(model, samples: Samples, output_name: str) -> torch.Tensor:
    """b_i = lambda_max(Ccl W Ccl^T) / lambda without the dynamics (N,); differentiable."""
    system = model.system
    output = system.output(output_name)
    gain = model.gain
    if gain is not None:
        K = gain(samples.x)
    else:

        def control(z, xr, ur):
            return model.controller(z, xr, ur)

        K = vmap(jacrev(control))(samples.x, samples.x_ref, samples.u_ref)
    W = model.metric(samples.x)
    C = torch.as_tensor(output.C, dtype=K.dtype)
    D = torch.as_tensor(output.D, dtype=K.dtype)
    Ccl = C + D @ K
    inner = Ccl @ W @ Ccl.transpose(-1, -2)
    return torch.linalg.eigvalsh(0.5 * (inner + inner.transpose(-1, -2)))[..., -1] / model.lam


def evaluate_objective(model, samples: Samples, objective: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(value to ascend (N,), lambda_max(Q) (N,) or NaN where not computed); differentiable.

    ``mu`` is log mu_i where Q < 0 and +inf where Q is not negative definite (there the
    point is already a counterexample and its gradient is zero)."""
    if objective.startswith("b:"):
        value = torch.log(_output_quantity(model, samples, objective[2:]))
        return value, torch.full_like(value, float("nan"))
    terms = sample_terms(
        model.system,
        model.metric,
        model.controller,
        samples.x,
        samples.x_ref,
        samples.u_ref,
        samples.w,
        model.lam,
        gain=model.gain,
    )
    q_max = torch.linalg.eigvalsh(terms.Q)[..., -1]
    if objective == "q":
        return q_max, q_max
    if objective == "mu":
        negative, mu = mu_requirement(terms)
        safe = torch.where(negative, mu, torch.ones_like(mu))
        value = torch.where(negative, torch.log(torch.clamp(safe, min=1e-300)), torch.full_like(mu, float("inf")))
        return value, q_max
    raise ValueError(f"unknown falsifier objective {objective!r}: use q, mu or b:<output>")


def _ascend(
    model, domain: SampleDomain, start: Samples, objective: str, settings: FalsifierSettings
) -> tuple[Samples, np.ndarray]:
    """Projected ascent from a chunk of starts: the best point of each start (in the search
    precision) and the objective at the starts."""
    widths = domain.widths(start.x.dtype)
    current = domain.project(start)
    best_values: torch.Tensor | None = None
    best = current
    moments = [torch.zeros_like(t) for t in (current.x, current.x_ref, current.u_ref, current.w)]
    squares = [torch.zeros_like(t) for t in moments]
    first_values = None
    for it in range(settings.iters + 1):
        leaves = [t.detach().clone().requires_grad_(True) for t in (current.x, current.x_ref, current.u_ref, current.w)]
        with torch.enable_grad():
            values, _ = evaluate_objective(model, Samples(*leaves), objective)
            finite = torch.isfinite(values)
            target = torch.where(finite, values, torch.zeros_like(values)).sum()
            grads = torch.autograd.grad(target, leaves, allow_unused=True)
        values = values.detach()
        if first_values is None:
            first_values = values.clone()
        if best_values is None:
            best_values = values.clone()
            best = Samples(*(t.detach().clone() for t in leaves))
        else:
            better = values > best_values
            best_values = torch.where(better, values, best_values)
            best = Samples(
                *(
                    torch.where(better[:, None], new.detach(), old)
                    for new, old in zip(leaves, (best.x, best.x_ref, best.u_ref, best.w))
                )
            )
        if it == settings.iters:
            break
        fraction = it / max(settings.iters - 1, 1)
        step = settings.step * (settings.final_step / settings.step) ** fraction
        # A point already infinite (Q not negative definite for ``mu``) stays where it is.
        frozen = ~finite
        moved = []
        for k, (leaf, grad, width) in enumerate(zip(leaves, grads, (widths.x, widths.x_ref, widths.u_ref, widths.w))):
            grad = torch.zeros_like(leaf) if grad is None else torch.nan_to_num(grad.detach())
            if settings.method == "sign":
                direction = torch.sign(grad)
            else:  # Adam on the width-normalised coordinates
                moments[k] = 0.9 * moments[k] + 0.1 * grad * width
                squares[k] = 0.999 * squares[k] + 0.001 * (grad * width) ** 2
                m_hat = moments[k] / (1 - 0.9 ** (it + 1))
                v_hat = squares[k] / (1 - 0.999 ** (it + 1))
                direction = m_hat / (torch.sqrt(v_hat) + 1e-12)
            update = step * width * direction
            update = torch.where(frozen[:, None], torch.zeros_like(update), update)
            moved.append(leaf.detach() + update)
        current = domain.project(Samples(*moved))
    assert first_values is not None
    return best, first_values.double().numpy()


def _in_precision(model, dtype: torch.dtype):
    """A shallow copy of the model whose networks compute in ``dtype`` (the file's are float64)."""
    # An explicit gain (RCCM-P, polynomials) is cheap already and its basis mixes precisions
    # under jvp: it is searched in float64. A model that says how to change its precision
    # (the gain form's networks, tubeplan.experimental.gain_form) is asked.
    if dtype != torch.float64 and hasattr(model, "in_precision"):
        return model.in_precision(dtype)
    if dtype == torch.float64 or model.gain is not None:
        return model
    search = copy.copy(model)
    search.metric = copy.deepcopy(model.metric).to(dtype)
    search.controller = copy.deepcopy(model.controller).to(dtype)
    return search


def _as_dtype(samples: Samples, dtype: torch.dtype) -> Samples:
    return Samples(*(t.detach().to(dtype) for t in (samples.x, samples.x_ref, samples.u_ref, samples.w)))


def _final_values(model, points: Samples, objective: str, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    """The objective and lambda_max(Q) at ``points`` in float64, (S,), (S,)."""
    values, q_max = [], []
    for lo in range(0, len(points), chunk):
        part = points.subset(slice(lo, lo + chunk))
        with torch.enable_grad():
            value, q = evaluate_objective(model, part, objective)
            if objective.startswith("b:"):
                q = evaluate_objective(model, part, "q")[1]
        values.append(value.detach().numpy())
        q_max.append(q.detach().numpy())
    return np.concatenate(values), np.concatenate(q_max)


def _pool_ranking(objective: str, pool_requirements: Requirements) -> np.ndarray:
    """Indices of the pool from worst to best for ``objective``."""
    if objective == "q":
        score = pool_requirements.q_max
    elif objective == "mu":
        score = np.where(np.isfinite(pool_requirements.mu), pool_requirements.mu, np.inf)
    else:
        score = pool_requirements.b[objective[2:]]
    return np.argsort(-score, kind="stable")


def restart_from_worst(
    model,
    objectives: list[str],
    settings: FalsifierSettings,
    pool: Samples,
    pool_requirements: Requirements,
    seed: int,
    domain: SampleDomain | None = None,
) -> FalsifierResult | None:
    """One restart round (``settings.refine_rounds``): the ``mu`` and ``b:<output>`` climbs of
    ``objectives``, every start taken from the worst points of ``pool`` where Q < 0 (mu_i grows
    without bound at that edge; a point where Q fails already leaves no tube). None when there is
    no such point or no tail climb to run."""
    tail = [o for o in objectives if o != "q"]
    counts = [settings.mu_starts if o == "mu" else settings.output_starts for o in tail]
    usable = np.flatnonzero(pool_requirements.q_negative)
    if not any(counts) or usable.size == 0:
        return None
    restart = replace(settings, worst_share=1.0, seed=seed)
    chosen = pool.subset(torch.as_tensor(usable))
    return falsify(model, tail, restart, domain=domain, pool=chosen, pool_requirements=pool_requirements.subset(usable))


def falsify(
    model,
    objectives: list[str],
    settings: FalsifierSettings = FalsifierSettings(),
    domain: SampleDomain | None = None,
    pool: Samples | None = None,
    pool_requirements: Requirements | None = None,
) -> FalsifierResult:
    """Run the ascent for every objective (``q``, ``mu``, ``b:<output>``) and return the best
    point of each start.  Starts: a share ``worst_share`` from the worst points of ``pool``
    (when given, with its requirements at the model's lambda), the rest fresh draws of the
    domain (uniform plus faces and corners).  Deterministic under ``settings.seed``."""
    system = model.system
    domain = domain or SampleDomain.of_model(model)
    begin = time.perf_counter()
    dtype = getattr(torch, settings.search_dtype)
    search_model = _in_precision(model, dtype)
    searches: dict[str, ObjectiveSearch] = {}
    for index, objective in enumerate(objectives):
        count = {"q": settings.starts, "mu": settings.mu_starts}.get(objective, settings.output_starts)
        if count == 0:
            continue
        rng = np.random.default_rng([settings.seed, 8191, index])
        from_pool = 0
        if pool is not None and pool_requirements is not None:
            from_pool = min(int(round(settings.worst_share * count)), len(pool))
        fresh = domain.sample(system, count - from_pool, rng, boundary_fraction=settings.boundary_fraction)
        starts = fresh
        if from_pool:
            assert pool is not None and pool_requirements is not None
            chosen = _pool_ranking(objective, pool_requirements)[:from_pool]
            starts = pool.subset(torch.as_tensor(np.sort(chosen))).cat(fresh)
        points, start_values = [], []
        for lo in range(0, len(starts), settings.chunk):
            part = _as_dtype(starts.subset(slice(lo, lo + settings.chunk)), dtype)
            best, first = _ascend(search_model, domain, part, objective, settings)
            points.append(_as_dtype(best, torch.float64))
            start_values.append(first)
        joined = points[0]
        for p in points[1:]:
            joined = joined.cat(p)
        # Reported and certified values are float64, whatever precision the search ran in.
        joined = domain.project(joined)
        values, q_max = _final_values(model, joined, objective, settings.chunk)
        searches[objective] = ObjectiveSearch(objective, values, joined, q_max, np.concatenate(start_values))
    return FalsifierResult(settings, searches, time.perf_counter() - begin, system)
