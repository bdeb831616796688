"""The paper's networks: a dual metric W(x) = L(x) L(x)^T + w_lb I and a tracking controller
u = u* + phi2(x, x - x*) tanh(phi1(x, x - x*) (x - x*)).

Both networks see only the states the dynamics depend on (translation invariance: PVTOL's
positions never enter).  When B is constant and its non-zero rows are an invertible block
(the actuated states), W is built block-triangularly so that its unactuated block depends
only on unactuated states; then C4 holds by construction (docs/design.md section 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from tubeplan.systems.base import ControlAffineSystem


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int, activation: type[nn.Module] = nn.Tanh) -> nn.Sequential:
    sizes = (inputs, *hidden)
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), activation()]
    layers.append(nn.Linear(sizes[-1], outputs))
    return nn.Sequential(*layers)


@dataclass(frozen=True)
class MetricStructure:
    """Which states feed which block of L, in the system's own state order."""

    unactuated: tuple[int, ...]
    """States whose rows of B are zero (the span of B_perp)."""
    actuated: tuple[int, ...]
    unactuated_inputs: tuple[int, ...]
    """States that the unactuated block of W may depend on."""
    full_inputs: tuple[int, ...]
    """States that the remaining blocks of W may depend on."""
    c4_by_construction: bool

    @classmethod
    def for_system(cls, system: ControlAffineSystem, unactuated_only: bool = False) -> MetricStructure:
        """``unactuated_only``: every block of W reads only the unactuated states (as the RCCM-P
        SDP metric W(phi, vx) does), so that Wdot never involves the input."""
        actuated = tuple(system.actuated_states)
        unactuated = tuple(i for i in range(system.n) if i not in actuated)
        dynamics = tuple(system.dynamics_states)
        if system.input_matrix_is_constant and len(actuated) == system.m:
            inputs = tuple(i for i in dynamics if i not in actuated) or dynamics[:1]
            return cls(unactuated, actuated, inputs, inputs if unactuated_only else dynamics, True)
        return cls(unactuated, actuated, dynamics, dynamics, False)


class DualMetric(nn.Module):
    """W(x) = L L^T + w_lb I.  forward: (..., n) -> (..., n, n), symmetric, >= w_lb I."""

    # buffers, registered in __init__
    order: torch.Tensor
    inverse_order: torch.Tensor
    unactuated_index: torch.Tensor
    full_index: torch.Tensor

    def __init__(
        self,
        system: ControlAffineSystem,
        w_lb: float = 0.1,
        hidden: tuple[int, ...] = (128, 128),
        unactuated_only: bool = False,
    ) -> None:
        super().__init__()
        self.n = system.n
        self.w_lb = float(w_lb)
        self.structure = MetricStructure.for_system(system, unactuated_only)
        s = self.structure
        self.register_buffer("order", torch.tensor(s.unactuated + s.actuated), persistent=False)
        self.register_buffer("inverse_order", torch.argsort(self.order), persistent=False)
        self.register_buffer("unactuated_index", torch.tensor(s.unactuated_inputs), persistent=False)
        self.register_buffer("full_index", torch.tensor(s.full_inputs), persistent=False)
        nu = len(s.unactuated)
        self.nu = nu
        self.top_net = mlp(len(s.unactuated_inputs), hidden, nu * nu)
        self.bottom_net = mlp(len(s.full_inputs), hidden, (self.n - nu) * self.n) if self.n > nu else None

    def factor(self, x: torch.Tensor) -> torch.Tensor:
        """L(x) in the system's state order, (..., n, n)."""
        batch = x.shape[:-1]
        nu, n = self.nu, self.n
        top = self.top_net(x[..., self.unactuated_index]).reshape(*batch, nu, nu)
        top = torch.cat([top, torch.zeros(*batch, nu, n - nu, dtype=x.dtype, device=x.device)], dim=-1)
        if self.bottom_net is None:
            factor_sorted = top
        else:
            bottom = self.bottom_net(x[..., self.full_index]).reshape(*batch, n - nu, n)
            factor_sorted = torch.cat([top, bottom], dim=-2)
        # rows and columns are in (unactuated, actuated) order; permute rows back
        return factor_sorted[..., self.inverse_order, :]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        L = self.factor(x)
        eye = torch.eye(self.n, dtype=x.dtype, device=x.device)
        return L @ L.transpose(-1, -2) + self.w_lb * eye


class TrackingController(nn.Module):
    """u = u* + phi2 tanh(phi1 (x - x*)); phi1: (c, n), phi2: (m, c), both networks of
    (dynamics states of x, x - x*).  forward: x, x_ref (..., n), u_ref (..., m) -> (..., m)."""

    # buffer, registered in __init__
    state_index: torch.Tensor

    def __init__(
        self, system: ControlAffineSystem, hidden: tuple[int, ...] = (128, 128), width: int | None = None
    ) -> None:
        super().__init__()
        self.n, self.m = system.n, system.m
        self.width = width or 3 * system.n
        self.register_buffer("state_index", torch.tensor(system.dynamics_states), persistent=False)
        inputs = len(system.dynamics_states) + system.n
        self.phi1 = mlp(inputs, hidden, self.width * self.n)
        self.phi2 = mlp(inputs, hidden, self.m * self.width)

    def forward(self, x: torch.Tensor, x_ref: torch.Tensor, u_ref: torch.Tensor) -> torch.Tensor:
        error = x - x_ref
        features = torch.cat([x[..., self.state_index], error], dim=-1)
        batch = x.shape[:-1]
        phi1 = self.phi1(features).reshape(*batch, self.width, self.n)
        phi2 = self.phi2(features).reshape(*batch, self.m, self.width)
        hidden = torch.tanh(phi1 @ error.unsqueeze(-1))
        return u_ref + (phi2 @ hidden).squeeze(-1)
