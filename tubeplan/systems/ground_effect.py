"""Ground-effect force of the Neural Lander: an analytic model and the ReLU network fitted to it.

The Neural Lander paper (Shi et al. 2019) learns the ground-effect force Fa(z, v) from
flight data; those weights are not licensed for reuse.  tubeplan instead fits a small
ReLU network to the classical Cheeseman-Bennett (1955) rotor ground-effect model with
its forward-flight correction,

    T_IGE / T_OGE = 1 / (1 - (R / (4 z_r))^2 / (1 + (V / v_i)^2)),

where z_r = z + rotor_height is the rotor plane's height above the ground, V the
horizontal speed and v_i = sqrt(T / (2 rho A)) the hover induced velocity of one rotor.
Fa is the extra thrust near the ground at hover thrust, (T_IGE / T_OGE - 1) m g, acting
upwards; the lateral components of the model are zero.  The fitted network keeps the
dynamics a real neural network, as in the paper, and the fit is reproducible from a seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class CheesemanBennett:
    """Parameters of the analytic ground-effect model (SI units)."""

    mass: float = 1.47
    """Vehicle mass in kg (the Neural Lander of the paper)."""
    gravity: float = 9.81
    rotor_radius: float = 0.114
    """Rotor radius R in m (a 9-inch propeller)."""
    rotor_height: float = 0.1
    """Height of the rotor plane above the state's z = 0 (landing gear), in m."""
    rotors: int = 4
    air_density: float = 1.225

    @property
    def induced_velocity(self) -> float:
        """Hover induced velocity of one rotor, sqrt(T / (2 rho A)), in m/s."""
        thrust_per_rotor = self.mass * self.gravity / self.rotors
        area = np.pi * self.rotor_radius**2
        return float(np.sqrt(thrust_per_rotor / (2 * self.air_density * area)))

    def force(self, z: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Ground-effect force. z (...,), velocity (..., 3) -> (..., 3) in N."""
        height = np.maximum(np.asarray(z, dtype=float) + self.rotor_height, 1e-6)
        horizontal_speed_sq = velocity[..., 0] ** 2 + velocity[..., 1] ** 2
        closeness = (self.rotor_radius / (4 * height)) ** 2
        ratio = 1.0 / (1.0 - closeness / (1.0 + horizontal_speed_sq / self.induced_velocity**2))
        force = np.zeros(np.shape(z) + (3,))
        force[..., 2] = (ratio - 1.0) * self.mass * self.gravity
        return force


Layers = list[tuple[np.ndarray, np.ndarray]]
"""ReLU MLP as a list of (weight (out, in), bias (out,)) pairs, ReLU between layers."""

NETWORK_INPUTS = ("pz", "vx", "vy", "vz")


@dataclass(frozen=True)
class GroundEffectFit:
    """A fitted network with the facts needed to reproduce and judge it."""

    layers: Layers
    model: CheesemanBennett
    seed: int
    hidden: tuple[int, ...]
    steps: int
    samples: int
    train_rmse: float
    test_rmse: float
    test_max_error: float

    def metadata(self) -> dict[str, str]:
        return {
            "source_model": "Cheeseman-Bennett (1955) rotor ground effect with forward-flight correction",
            "model_parameters": repr(asdict(self.model)),
            "inputs": ",".join(NETWORK_INPUTS),
            "outputs": "Fa_x,Fa_y,Fa_z (N)",
            "seed": str(self.seed),
            "hidden": ",".join(map(str, self.hidden)),
            "steps": str(self.steps),
            "samples": str(self.samples),
            "train_rmse": f"{self.train_rmse:.6g}",
            "test_rmse": f"{self.test_rmse:.6g}",
            "test_max_error": f"{self.test_max_error:.6g}",
        }


def _sample_inputs(
    rng: np.random.Generator, count: int, z_range: tuple[float, float], near_ground: float = 0.0
) -> np.ndarray:
    """Uniform samples of (z, vx, vy, vz); a fraction ``near_ground`` of the heights is drawn
    from the lowest tenth of the range, where the force is steepest."""
    low = np.array([z_range[0], -1.0, -1.0, -1.0])
    high = np.array([z_range[1], 1.0, 1.0, 1.0])
    samples = low + (high - low) * rng.random((count, 4))
    low_band = rng.random(count) < near_ground
    samples[low_band, 0] = z_range[0] + 0.1 * (z_range[1] - z_range[0]) * rng.random(low_band.sum())
    return samples


def fit_ground_effect(
    seed: int = 0,
    model: CheesemanBennett = CheesemanBennett(),
    hidden: tuple[int, ...] = (25, 30, 15),
    samples: int = 20_000,
    steps: int = 3_000,
    z_range: tuple[float, float] = (0.0, 2.0),
    test_samples: int = 200_000,
) -> GroundEffectFit:
    """Fit a ReLU network (4 inputs -> hidden -> 3 outputs) to ``model`` on the lander's domain.

    Half the training heights lie in the lowest tenth of the range, where the force is
    steepest; the reported errors are measured on ``test_samples`` fresh uniform samples.
    Deterministic for a given seed (CPU).
    """
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    train_x = _sample_inputs(rng, samples, z_range, near_ground=0.5)
    test_x = _sample_inputs(rng, test_samples, z_range)
    train_y = model.force(train_x[:, 0], train_x[:, 1:])
    test_y = model.force(test_x[:, 0], test_x[:, 1:])

    sizes = (4, *hidden, 3)
    modules: list[torch.nn.Module] = []
    for index in range(len(sizes) - 1):
        modules.append(torch.nn.Linear(sizes[index], sizes[index + 1], dtype=torch.float64))
        if index < len(sizes) - 2:
            modules.append(torch.nn.ReLU())
    net = torch.nn.Sequential(*modules)
    inputs = torch.as_tensor(train_x)
    targets = torch.as_tensor(train_y)
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, steps)
    for _ in range(steps):
        optimiser.zero_grad()
        loss = torch.mean((net(inputs) - targets) ** 2)
        loss.backward()
        optimiser.step()
        schedule.step()

    linear = [module for module in net if isinstance(module, torch.nn.Linear)]
    layers = [(lin.weight.detach().numpy().copy(), lin.bias.detach().numpy().copy()) for lin in linear]
    train_error = evaluate_layers(layers, train_x) - train_y
    test_error = evaluate_layers(layers, test_x) - test_y
    return GroundEffectFit(
        layers=layers,
        model=model,
        seed=seed,
        hidden=tuple(hidden),
        steps=steps,
        samples=samples,
        train_rmse=float(np.sqrt(np.mean(train_error**2))),
        test_rmse=float(np.sqrt(np.mean(test_error**2))),
        test_max_error=float(np.max(np.abs(test_error))),
    )


def evaluate_layers(layers: Layers, inputs: np.ndarray) -> np.ndarray:
    """Evaluate a ReLU MLP. (..., in) -> (..., out)."""
    h = np.asarray(inputs, dtype=float)
    for index, (weight, bias) in enumerate(layers):
        h = h @ weight.T + bias
        if index < len(layers) - 1:
            h = np.maximum(h, 0.0)
    return h


def layers_to_tensors(layers: Layers) -> dict[str, np.ndarray]:
    """The network as named arrays (``layer{i}.weight``, ``layer{i}.bias``), for safetensors."""
    tensors = {}
    for index, (weight, bias) in enumerate(layers):
        tensors[f"layer{index}.weight"] = np.ascontiguousarray(weight)
        tensors[f"layer{index}.bias"] = np.ascontiguousarray(bias)
    return tensors


def layers_from_tensors(tensors: dict[str, np.ndarray], source: str = "ground-effect network") -> Layers:
    """The network that :func:`layers_to_tensors` wrote; a wrong shape raises ``ValueError`` naming ``source``."""
    layers = []
    index = 0
    while f"layer{index}.weight" in tensors:
        layers.append((np.asarray(tensors[f"layer{index}.weight"]), np.asarray(tensors[f"layer{index}.bias"])))
        index += 1
    if not layers or layers[0][0].shape[1] != len(NETWORK_INPUTS) or layers[-1][0].shape[0] != 3:
        raise ValueError(f"{source}: expected a network with {len(NETWORK_INPUTS)} inputs and 3 outputs")
    return layers
