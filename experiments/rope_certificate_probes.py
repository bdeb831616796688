#!/usr/bin/env python
"""What any contraction certificate of the rope must overcome (issue 15, docs/rope.md), measured
before any network is trained:

    experiments/rope_certificate_probes.py linear      # constant metric + LQR gain, boxes about hanging
    experiments/rope_certificate_probes.py variation   # ||A(x) - A(hanging)||, true rope and learned model
    experiments/rope_certificate_probes.py modes       # open-loop modes, PBH controllability, LQR decay
    experiments/rope_certificate_probes.py error-by-box  # the lumped residual over boxes about hanging
    experiments/rope_certificate_probes.py lqr-peak    # worst-case deviations of an LQR under the bound
    experiments/rope_certificate_probes.py damping     # the whole chain again at 1x, 3x, 10x joint damping
    experiments/rope_certificate_probes.py error-on-box  # the sigma a certificate on a box must reach
    experiments/rope_certificate_probes.py linear-start  # the untrained linear start, verified
    experiments/rope_certificate_probes.py ellipsoid   # exact worst case vs a constant metric's tube

``--models-dir DIR`` reads the learned rope from ``DIR/rope_dynamics.safetensors`` instead of the
shipped one (to compare fits: ``tubeplan rope fit --out DIR/rope_dynamics.safetensors``).

Boxes are ``s * X`` about the hanging state (s the share of X's half-widths); Jacobians are the
CasADi ones of the systems' single definition; seed 0 throughout.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.linalg

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan import files  # noqa: E402
from tubeplan.systems.linear import linearise, lqr, peak_gain  # noqa: E402

MODELS_DIR: Path | None = None
"""Where the learned rope's parameters are read from (None: the shipped models/)."""


def load_system(name: str):
    return files.load_system(name, models_dir=MODELS_DIR)


def jacobians(system, states: np.ndarray) -> np.ndarray:
    """(N, n) -> (N, n, n): df/dx at each state (CasADi)."""
    A = system.casadi_functions["A"]
    zero_u, zero_w = np.zeros(system.m), np.zeros(system.p)
    return np.stack([np.array(A(x, zero_u, zero_w)) for x in states])


def box_samples(system, share: float, count: int, rng: np.random.Generator) -> np.ndarray:
    return system.X.center + share * rng.uniform(-1, 1, (count, system.n)) * system.X.half_width


def linear() -> None:
    rng = np.random.default_rng(0)
    for name in ("rope", "rope_true"):
        system = load_system(name)
        # The gripper position weighted (see modes()): the slowest closed-loop mode is the rope's.
        A0, B, K = _position_weighted_lqr(system)
        closed = A0 + B @ K
        rate = -np.linalg.eigvals(closed).real.max()
        lam = 0.1 * rate
        # The metric of the closed loop shifted by 1.5 lambda, so that it certifies lambda at x0 with room.
        M = scipy.linalg.solve_continuous_lyapunov((closed + 1.5 * lam * np.eye(system.n)).T, -np.eye(system.n))
        print(
            f"{name}: LQR (Q = diag(100 p, 10 v, 1 rope), R = 0.01 I; slowest mode {rate:.2f} 1/s), "
            f"constant Lyapunov metric, lambda {lam:.3f}"
        )
        for share in (0.0, 0.01, 0.02, 0.05, 0.1, 0.2):
            A = jacobians(system, box_samples(system, share, 500, rng))
            Q = np.einsum("ij,bjk->bik", M, A + B @ K)
            Q = Q + Q.transpose(0, 2, 1) + 2 * lam * M
            worst = np.linalg.eigvalsh(Q)[:, -1]
            print(f"  box {share:.1%} of X: Q negative definite at {np.mean(worst < 0):.1%} of 500 samples")


def variation() -> None:
    rng = np.random.default_rng(0)
    for name in ("rope_true", "rope"):
        system = load_system(name)
        A0 = jacobians(system, system.equilibrium_state[None])[0]
        for share in (0.005, 0.02, 0.05, 0.2):
            A = jacobians(system, box_samples(system, share, 200, rng))
            gap = np.linalg.norm(A - A0, 2, axis=(1, 2))
            print(
                f"{name}: box {share:.1%} of X: ||A - A(hanging)|| median {np.median(gap):.3g}, max {gap.max():.3g}"
                f" (||A(hanging)|| {np.linalg.norm(A0, 2):.3g})"
            )


def modes() -> None:
    for name in ("rope_true", "rope"):
        system = load_system(name)
        x0 = system.equilibrium_state
        A0, B = jacobians(system, x0[None])[0], system.B(x0)
        values, left = scipy.linalg.eig(A0, left=True, right=False)
        reach = np.linalg.norm(left.conj().T @ B, axis=1) / np.linalg.norm(left, axis=0)
        print(f"{name}: open-loop modes (real, imag, |w' B|)")
        for i in np.argsort(values.real):
            print(f"  {values[i].real:9.4f} {values[i].imag:+9.3f}j  {reach[i]:.2e}")
        # With Q = q I the slowest closed-loop mode is the gripper's position, not the rope: the
        # momenta carry the gripper velocity (L_k ~ 2 v), so the cost weighs v about 37 times as
        # much as p and the cheap-control pole tends to sqrt(1/37) = 0.164.  Weighting the gripper
        # position more moves it; the rope's own modes are then the slowest.
        weightings = [(q, q, q, r) for q, r in ((1.0, 1.0), (10.0, 1.0), (100.0, 1.0), (1.0, 0.01))]
        weightings += [(100.0, 10.0, 1.0, 0.01), (1e3, 100.0, 1.0, 1e-3)]
        for position, velocity, rope, r in weightings:
            weights = np.array([position] * 2 + [velocity] * 2 + [rope] * (system.n - 4))
            uniform = position == velocity == rope
            q_text = f"{position:g} I" if uniform else f"diag(p {position:g}, v {velocity:g}, rope {rope:g})"
            closed = A0 + B @ lqr(A0, B, np.diag(weights), r * np.eye(system.m))
            values, vectors = np.linalg.eig(closed)
            slowest = int(np.argmax(values.real))
            mode = np.abs(vectors[:, slowest])
            where = system.state_names[int(np.argmax(mode))]
            print(
                f"  LQR Q = {q_text}, R = {r:g} I: slowest closed-loop decay {-values[slowest].real:.4f} 1/s "
                f"(mode largest in {where})"
            )


def _position_weighted_lqr(system) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A at hanging, B, K): the LQR of the linearisation with the gripper position weighted
    (Q = diag(100 p, 10 v, 1 rope), R = 0.01 I), whose slowest closed-loop mode is the rope's."""
    x0 = system.equilibrium_state
    A0, B = jacobians(system, x0[None])[0], system.B(x0)
    weights = np.diag([100.0] * 2 + [10.0] * 2 + [1.0] * (system.n - 4))
    return A0, B, lqr(A0, B, weights, 0.01 * np.eye(system.m))


def error_by_box() -> None:
    """The lumped residual (model error + the free-end force at its bound) in units of the shipped
    bound (1 = rho, the held-out maximum), at uniform samples of boxes about hanging."""
    from tubeplan.rope.dynamics_fit import residual_terms

    rope, true_rope = load_system("rope"), load_system("rope_true")
    bound = rope.disturbance_scale  # rho s, per learned row
    rng = np.random.default_rng(0)
    print(
        "lumped residual ||e / (rho s)|| + ||Bw_force / (rho s)||, in units of the shipped bound "
        "(3,000 samples per box)"
    )
    for share in (0.02, 0.05, 0.1, 0.2, 0.5, 1.0):
        x = box_samples(rope, share, 3000, rng)
        error, channel = residual_terms(true_rope, rope, x)
        model = np.linalg.norm(error / bound, axis=-1)
        force = np.linalg.norm(channel / bound[None, :, None], ord=2, axis=(-2, -1))
        lumped = model + force
        print(
            f"  box {share:.0%} of X: max {lumped.max():.3f}, 99.9% {np.quantile(lumped, 0.999):.3f}; "
            f"model error alone max {model.max():.3f}, the force alone max {force.max():.3f}"
        )


def impulse_l1(closed: np.ndarray, channel: np.ndarray, outputs: np.ndarray) -> np.ndarray:
    """(k,): the L1 norm of the impulse response of each row C_i of ``outputs`` (k, n), the exact
    worst case of output i of the linear loop under any ||w|| <= 1."""
    return np.array([peak_gain(closed, channel, outputs[[i]]) for i in range(outputs.shape[0])])


def lqr_worst_case(rope) -> tuple[float, np.ndarray, np.ndarray]:
    """(slowest closed-loop decay, worst-case deviation / X half-width per state (n,), worst-case
    input deviation (m,)) of the learned rope's linearisation at hanging under the position-weighted
    LQR and its lumped bound (||w|| <= 1): the L1 norm of each row of the impulse response,
    int ||e_i' exp(A_cl t) Bw|| dt, which is the exact worst case of a linear loop."""
    A0, B, K = _position_weighted_lqr(rope)
    closed = A0 + B @ K
    peak = impulse_l1(closed, rope.Bw(rope.equilibrium_state), np.vstack([np.eye(rope.n), K]))
    peak_state, peak_input = peak[: rope.n], peak[rope.n :]
    return float(-np.linalg.eigvals(closed).real.max()), peak_state / rope.X.half_width, peak_input


def lqr_peak() -> None:
    """Worst-case deviation per state under the position-weighted LQR and the lumped bound."""
    rope = load_system("rope")
    slowest, ratio, peak_input = lqr_worst_case(rope)
    print(
        f"learned rope, LQR (slowest mode {slowest:.2f} 1/s) under the lumped bound: "
        "worst-case deviation / X half-width per state"
    )
    print("  " + ", ".join(f"{name} {value:.3g}" for name, value in zip(rope.state_names, ratio)))
    print(f"  input (m/s^2): {', '.join(f'{v:.3g}' for v in peak_input)} (U half-width 1)")
    rope_states = slice(2, rope.n)
    print(
        f"  the smallest ratio among the dynamics states: {ratio[rope_states].min():.3g}; a bound "
        f"{1 / ratio[rope_states].max():.3g} times the model's would bring every state inside X"
    )


def damping() -> None:
    """The chain (demonstrations, fit, bound, LQR worst case) on true ropes with 1, 3 and 10 times
    the joint damping, at RK4 steps of 1 ms (10 times the damping is unstable at the shipped 10 ms).
    Each fit is judged against its own bound."""
    from tubeplan.rope.demonstrations import DemonstrationSettings, generate_demonstrations, split_trajectories
    from tubeplan.rope.dynamics_fit import FitSettings, fit_dynamics, flat_parameters, model_error_bound
    from tubeplan.systems.learned_dynamics import LEARNED_ROWS, LearnedRope
    from tubeplan.systems.rope import DAMPING, Rope

    for multiple in (1.0, 3.0, 10.0):
        true_rope = Rope(damping=multiple * DAMPING)
        fastest = float(np.abs(np.linalg.eigvals(jacobians(true_rope, true_rope.equilibrium_state[None])[0])).max())
        data = generate_demonstrations(true_rope, DemonstrationSettings(dt=0.001, record_every=20))
        for key in ("x", "u", "xdot"):
            data[key] = np.asarray(data[key], dtype=np.float64)
        settings = FitSettings()
        train, held = split_trajectories(data["x"].shape[0], settings.held_out_fraction, settings.seed)
        layers, linear, _ = fit_dynamics(true_rope, data, train, settings)
        unscaled = LearnedRope(layers, np.ones(len(LEARNED_ROWS)), linear)
        x, u, xdot = flat_parameters(data, held)
        rows = list(LEARNED_ROWS)
        rate_error = float(np.linalg.norm((unscaled.xdot(x, u) - xdot)[:, rows]) / np.linalg.norm(xdot[:, rows]))
        bound = model_error_bound(true_rope, unscaled, {"held_out": x})
        model = LearnedRope(layers, np.asarray(bound["disturbance_scale"]), linear)
        slowest, ratio, _ = lqr_worst_case(model)
        dynamics = ratio[2:]
        print(
            f"damping x{multiple:g}: fastest open-loop mode |eig| {fastest:.0f} 1/s; held-out rate error "
            f"{rate_error:.1%}, rho {bound['rho']:.1f}, mean rho s {np.mean(bound['disturbance_scale']):.1f}; "
            f"LQR (slowest {slowest:.2f} 1/s) worst case / X {dynamics.min():.2g} to {dynamics.max():.3g}, "
            f"bound factor needed {1 / dynamics.max():.3g}",
            flush=True,
        )


def error_on_box() -> None:
    """The disturbance bound a certificate of the learned rope over a box about hanging needs so
    that it covers the true rope there: the lumped residual in units of the model's Bw_hat (the
    sigma it must be certified at), largest over 20,000 uniform samples and a 400-start projected
    sign ascent of 50 steps, on the boxes the certified models of docs/rope.md use."""
    import torch

    from tubeplan.systems.learned_dynamics import LEARNED_ROWS

    rope, true_rope = load_system("rope"), load_system("rope_true")
    rows = list(LEARNED_ROWS)
    scale = torch.as_tensor(rope.disturbance_scale)  # rho s: Bw_hat = [0; diag(rho s)]

    def needed_sigma(x: torch.Tensor) -> torch.Tensor:  # (N, n) -> (N,)
        error = (true_rope.f(x) - rope.f(x))[:, rows] / scale
        force = true_rope.Bw(x)[:, rows] / scale[:, None]
        return torch.linalg.vector_norm(error, dim=-1) + torch.linalg.matrix_norm(force, ord=2)

    rng = np.random.default_rng(0)
    for share in (0.0025, 0.01, 0.02, 0.05):
        low = torch.as_tensor(rope.X.center - share * rope.X.half_width)
        high = torch.as_tensor(rope.X.center + share * rope.X.half_width)
        sampled = needed_sigma(torch.as_tensor(box_samples(rope, share, 20000, rng))).max()
        x = torch.as_tensor(box_samples(rope, share, 400, rng)).requires_grad_(True)
        step = 0.05 * (high - low)
        for _ in range(50):
            (gradient,) = torch.autograd.grad(needed_sigma(x).sum(), x)
            with torch.no_grad():
                x = torch.clamp(x + step * torch.sign(gradient), low, high)
                step = 0.93 * step
            x.requires_grad_(True)
        climbed = needed_sigma(x.detach()).max()
        print(
            f"  box {share:.2%} of X: sigma needed {max(float(sampled), float(climbed)):.4g} "
            f"(20,000 samples {float(sampled):.4g}, ascent {float(climbed):.4g})"
        )


def ellipsoid() -> None:
    """The cost of one constant-metric ellipsoid on the true rope at hanging: for the prescribed-
    degree LQR of the linear start (rate 0.4, Bryson's weights over X), the exact worst case of
    the free-end force alone (the impulse response's L1 norm) against the RCCM tube of a constant
    metric (mu and the tubes of the conditions at x = x*), per unit sigma, over X's half-widths."""
    true_rope = load_system("rope_true")
    A, B, Bw = linearise(true_rope)
    half, n, rate = true_rope.X.half_width, true_rope.n, 0.4
    bryson = np.diag(1.0 / half**2)
    closed = A + B @ lqr(A, B, bryson, np.eye(true_rope.m), shift=2 * rate)
    worst = impulse_l1(closed, Bw, np.eye(n))
    dynamics = slice(2, n)
    print(f"  exact worst case of the force (L1), largest over X's half-widths: {(worst / half)[dynamics].max():.3g}")
    for label, right in (("-I", np.eye(n)), ("-D (Bryson)", bryson)):
        best = np.inf
        for lam in rate * np.array([0.5, 1.0, 2.0, 3.0]):
            M = scipy.linalg.solve_continuous_lyapunov((closed + 0.75 * lam * np.eye(n)).T, -right)
            M = 0.5 * (M + M.T)
            Q = closed.T @ M + M @ closed + lam * M
            MBw = M @ Bw
            mu = np.linalg.eigvalsh(MBw.T @ np.linalg.solve(-Q, MBw)).max()
            tubes = np.sqrt(mu * np.diag(np.linalg.inv(M)) / lam)
            best = min(best, float((tubes / half)[dynamics].max()))
        print(f"  RCCM tube of the constant metric of the Lyapunov equation with {label}: {best:.3g}")


def box_config(system_name: str, share: float, sigma: float, epochs: int = 0) -> dict:
    """A training config whose certified domain is ``share`` of X's half-widths in every dynamics
    state, and its error box in every state, started from the linearisation (lambda trained 0.4,
    mu trained)."""
    system = load_system(system_name)
    dynamics = [system.state_names[i] for i in system.dynamics_states]
    half = dict(zip(system.state_names, system.X.half_width))
    domain = {name: [-share * float(half[name]), share * float(half[name])] for name in dynamics}
    # The error box in every state, the gripper's position too: the controller reads x - x*, and
    # a position error of X's 1 m against errors of millimetres elsewhere saturates its tanh.
    errors = {name: share * float(value) for name, value in half.items()}
    return dict(
        system=system_name,
        objective="eigen",
        hidden=[32, 32],
        samples=6144,
        batch_size=512,
        epochs=epochs,
        mining_samples=2048,
        outputs=["position", "input"],
        lr_schedule="cosine",
        sigma=sigma,
        certified_domain=domain,
        error_box=errors,
        lam=0.2,
        lam_margin=0.2,
        train_mu=True,
        linear_start=True,
    )


def linear_start_probe() -> None:
    """The linear start alone (epochs 0), verified: on the true rope over 2% of X at sigma 0.04
    (a free-end force up to 0.8 mN), and on the learned rope over 1% and 0.25% of X at sigma 0.01.
    The configs and models stay in runs/rope_linear_start/."""
    import yaml

    from tubeplan.cli import main as tubeplan_main

    if MODELS_DIR is not None:
        raise SystemExit("linear-start reads the shipped learned rope (no --models-dir)")
    folder = ROOT / "runs" / "rope_linear_start"  # the models stay there for a longer verification
    folder.mkdir(parents=True, exist_ok=True)
    for system_name, share, sigma in (("rope_true", 0.02, 0.04), ("rope", 0.01, 0.01), ("rope", 0.0025, 0.01)):
        stem = f"{system_name}_box{share:g}"
        config = folder / f"{stem}.yaml"
        config.write_text(yaml.safe_dump(box_config(system_name, share, sigma)))
        print(f"== {system_name}: the linear start over {share:.2%} of X, sigma {sigma}", flush=True)
        out = folder / f"{stem}.safetensors"
        arguments = ["train", system_name, "--config", str(config), "--out", str(out), "--verify-samples", "20000"]
        tubeplan_main(arguments + ["--falsifier-starts", "400", "--falsifier-iters", "20"])


def main(argv: list[str]) -> int:
    global MODELS_DIR
    if len(argv) == 3 and argv[1] == "--models-dir":
        MODELS_DIR = Path(argv[2])
        argv = argv[:1]
    probes = {
        "linear": linear,
        "variation": variation,
        "modes": modes,
        "error-by-box": error_by_box,
        "lqr-peak": lqr_peak,
        "damping": damping,
        "error-on-box": error_on_box,
        "linear-start": linear_start_probe,
        "ellipsoid": ellipsoid,
    }
    if len(argv) != 1 or argv[0] not in probes:
        print(__doc__)
        return 2
    probes[argv[0]]()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
