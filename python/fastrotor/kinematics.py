"""Euler-sequence kinematics (DESIGN.md section 1), vectorized over leading axes.

``R(eta) = R_a(eta3) R_b(eta2) R_c(eta1)`` maps body to world for the sequence ``"abc"``;
``omega = W(eta) eta_dot``. The sequences are ``SEQUENCES``; ``"zyx"`` (yaw, pitch, roll) is the
paper's.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from . import _checks, _core

SEQUENCES = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz")


def _vectors(name: str, value: Any) -> tuple[np.ndarray, tuple[int, ...]]:
    arr = _checks.floats(name, value)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise _checks.shape_error(name, "(..., 3)", arr)
    return np.ascontiguousarray(arr.reshape(-1, 3)), arr.shape[:-1]


def _apply(fn: Callable[..., np.ndarray], eta: Any, sequence: str, tail: tuple[int, ...]) -> np.ndarray:
    flat, lead = _vectors("eta", eta)
    out = fn(flat, _checks.string("sequence", sequence))
    return np.asarray(out).reshape(lead + tail)


def rotation_matrix(eta: Any, sequence: str = "zyx") -> np.ndarray:
    """``R(eta)``, body to world: (..., 3) -> (..., 3, 3)."""
    return _apply(_core.rotation_matrix, eta, sequence, (3, 3))


def w_matrix(eta: Any, sequence: str = "zyx") -> np.ndarray:
    """``W(eta)`` with ``omega_body = W eta_dot`` (paper eq. 9): (..., 3) -> (..., 3, 3)."""
    return _apply(_core.w_matrix, eta, sequence, (3, 3))


def w_partials(eta: Any, sequence: str = "zyx") -> np.ndarray:
    """``dW/deta_k``: (..., 3) -> (..., 3, 3, 3), index ``[..., k, :, :]`` for ``eta_{k+1}``."""
    return _apply(_core.w_partials, eta, sequence, (3, 3, 3))


def singularity_distance(eta: Any, sequence: str = "zyx") -> np.ndarray:
    """Distance (rad) of the middle angle from its singular value (``cos eta2 = 0`` for
    Tait-Bryan, ``sin eta2 = 0`` for proper Euler sequences): (..., 3) -> (...)."""
    return _apply(_core.singularity_distance, eta, sequence, ())


def coriolis(eta: Any, eta_dot: Any, inertia: Any, sequence: str = "zyx") -> np.ndarray:
    """The Coriolis/centrifugal term ``C(eta, eta_dot) eta_dot`` of the Lagrangian
    ``L = 1/2 omega^T J omega`` (DESIGN.md section 3): (..., 3), (..., 3) -> (..., 3)."""
    e, lead = _vectors("eta", eta)
    ed, lead_d = _vectors("eta_dot", eta_dot)
    if lead != lead_d:
        raise ValueError(f"eta_dot must have the shape of eta {lead + (3,)}, got {lead_d + (3,)}")
    j = _checks.floats("inertia", inertia)
    if j.shape == (3,):
        j = np.diag(j)
    if j.shape != (3, 3):
        raise _checks.shape_error("inertia", "(3,) or (3, 3)", j)
    out = _core.coriolis(e, ed, np.ascontiguousarray(j).ravel(), _checks.string("sequence", sequence))
    return np.asarray(out).reshape(lead + (3,))
