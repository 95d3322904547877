"""Control Lyapunov function (CLF) goal term of a single-integrator robot.

Follows CoBL-Diffusion (Mizuta & Leung, IROS 2024), as used by the paper (IMLE-GMPC, IV-D) for goal progress:
`V = ||p - g||^2` and the residual of the CLF condition `dV/dt + l V <= 0` for p' = u,
`c_t = -(2 (p - g) . u + l V)` with l = 0.5, which is >= 0 where the condition holds; the penalty is the sum
over time of its negative parts.

Shapes: T steps, any leading batch dims `...`; numpy arrays or torch tensors. Deviation: none.
"""

from __future__ import annotations

from imlectl.control._ops import Array, negative_part

CLF_RATE: float = 0.5  # decay rate l of the CLF condition (CoBL)


def lyapunov(position: Array, goal: Array) -> Array:
    """V = ||p - g||^2: position (..., T, 2), goal (..., 2) -> (..., T)."""
    diff = position - goal[..., None, :]
    return (diff * diff).sum(-1)


def clf_residual(position: Array, control: Array, goal: Array, rate: float = CLF_RATE) -> Array:
    """c_t = -(2 (p - g) . u + l V): position, control (..., T, 2), goal (..., 2) -> (..., T)."""
    diff = position - goal[..., None, :]
    return -(2.0 * (diff * control).sum(-1) + rate * (diff * diff).sum(-1))


def clf_penalty(residual: Array) -> Array:
    """Sum over time of the negative parts of the CLF residuals: (..., T) -> (...,), <= 0."""
    return negative_part(residual).sum(-1)
