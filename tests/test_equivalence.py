"""r-E-L and N-E are the same dynamics; the literature E-L model is not (docs/design.md section 3).

* ``Simulator.derivative`` of the revised Euler-Lagrange model (``"rel"``) equals that of
  Newton-Euler (``"ne"``, integrated in ``[p, eta, v, omega]`` and converted to canonical ``q``
  by the chain rule) at random states, for all 12 sequences, random symmetric positive-definite
  (not diagonal) inertias, random rotor layouts (3-8 rotors, random positions and spins), random
  rotor speeds and accelerations, gyroscopic torque on and off, rotor-acceleration reaction on
  and off.
* Both equal a reference written here in numpy straight from docs/design.md (rotor moments from the
  rotor positions, Euler's equations, ``eta_ddot = W^-1 (omega_dot - W_dot eta_dot)``), so a
  mistake shared by the two Rust models cannot hide.
* The literature E-L model differs from r-E-L by exactly ``J_R^-1 (I - W^T)(M + M_g)``.

Norm: the canonical derivative has four blocks with different units (``p_dot``, ``eta_dot``,
``p_ddot``, ``eta_ddot``). Per state and per block, ``max|a - b| <= 1e-10 (max|a| + max|b|)``
(max-norm over the block's three components, relative to the block's own scale).
"""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr

RTOL = 1e-10
MARGIN = 0.1  # rad: minimum distance of the middle angle from its singular value
BLOCKS = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12))
PROPER = {s: s[0] == s[2] for s in fr.SEQUENCES}


# -- random problems ------------------------------------------------------------------------------


def random_spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    """J = Q diag(d) Q^T with a random rotation Q and principal moments in [scale, 2 scale]
    (which satisfy the triangle inequality of a physical body). Exactly symmetric."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    j = q @ np.diag(scale * rng.uniform(1.0, 2.0, 3)) @ q.T
    return 0.5 * (j + j.T)


def random_vehicle(rng: np.random.Generator) -> fr.Vehicle:
    """3-8 rotors at random (distinct) positions with random spins, random parameters."""
    n = int(rng.integers(3, 9))
    positions: list[np.ndarray] = []
    while len(positions) < n:
        p = rng.uniform(-0.4, 0.4, 3) * np.array([1.0, 1.0, 0.25])
        if all(np.linalg.norm(p - o) > 0.02 for o in positions):
            positions.append(p)
    rotors = [fr.Rotor(position=tuple(p), spin=int(rng.choice([-1, 1]))) for p in positions]
    inertia = random_spd(rng, rng.uniform(0.005, 0.05))
    assert np.max(np.abs(inertia - np.diag(np.diag(inertia)))) > 1e-4 * np.max(inertia)
    return fr.Vehicle(
        mass=rng.uniform(0.3, 3.0),
        inertia=inertia,
        rotors=rotors,  # type: ignore[arg-type]  # a list works; vehicle.py annotates a tuple
        k_thrust=rng.uniform(1e-6, 2e-5),
        k_drag=rng.uniform(0.0, 5e-7),
        rotor_inertia=rng.uniform(1e-6, 1e-4),
        gravity=9.81,
    )


def random_middle_angles(rng: np.random.Generator, n: int, sequence: str) -> np.ndarray:
    """Middle angles in [-2 pi, 2 pi] at least MARGIN rad from the singular values
    (cos = 0 for Tait-Bryan, sin = 0 for proper Euler), by rejection."""
    out = np.empty(0)
    while out.size < n:
        e2 = rng.uniform(-2 * np.pi, 2 * np.pi, 2 * n)
        measure = np.abs(np.sin(e2)) if PROPER[sequence] else np.abs(np.cos(e2))
        out = np.concatenate([out, e2[measure >= np.sin(MARGIN)]])
    return out[:n]


def random_states(rng: np.random.Generator, n: int, sequence: str) -> np.ndarray:
    q = np.empty((n, 12))
    q[:, 0:3] = rng.uniform(-10, 10, (n, 3))
    q[:, 3] = rng.uniform(-2 * np.pi, 2 * np.pi, n)
    q[:, 4] = random_middle_angles(rng, n, sequence)
    q[:, 5] = rng.uniform(-2 * np.pi, 2 * np.pi, n)
    q[:, 6:9] = rng.uniform(-5, 5, (n, 3))
    q[:, 9:12] = rng.uniform(-3, 3, (n, 3))
    return q


def block_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per state, the worst over the four blocks of max|a - b| / (max|a| + max|b|)."""
    worst = np.zeros(a.shape[0])
    for s in BLOCKS:
        num = np.max(np.abs(a[:, s] - b[:, s]), axis=1)
        den = np.max(np.abs(a[:, s]), axis=1) + np.max(np.abs(b[:, s]), axis=1)
        worst = np.maximum(worst, np.divide(num, den, out=np.zeros_like(num), where=den > 0))
    return worst


def simulators(vehicle, sequence, gyroscopic, rotor_acceleration):
    kw = {"sequence": sequence, "gyroscopic": gyroscopic, "rotor_acceleration": rotor_acceleration}
    return {m: fr.Simulator(vehicle, model=m, **kw) for m in fr.MODELS}


# -- an independent reference, straight from docs/design.md sections 2 and 3 ---------------------------


def rotor_wrench(vehicle: fr.Vehicle, u: np.ndarray, u_dot: np.ndarray):
    """T, M = sum r_i x (k u_i^2 e3) - b sum s_i u_i^2 e3, Omega_r, Omega_r_dot from the rotors
    (``Omega_r = sum s_i u_i``, or ``sum u_i`` for ``gyroscopic_sum="unsigned"``: section 7)."""
    r = np.array([rot.position for rot in vehicle.rotors])
    s = np.array([rot.spin for rot in vehicle.rotors], dtype=float)
    g = s if vehicle.gyroscopic_sum == "signed" else np.ones_like(s)
    f = vehicle.k_thrust * u**2
    thrust = f.sum(axis=1)
    moment = np.cross(r[None, :, :], f[:, :, None] * np.array([0.0, 0.0, 1.0])).sum(axis=1)
    moment[:, 2] -= vehicle.k_drag * (s * u**2).sum(axis=1)
    return thrust, moment, (g * u).sum(axis=1), (g * u_dot).sum(axis=1)


def reference_derivative(vehicle, sequence, gyroscopic, rotor_acceleration, q, u, u_dot):
    eta, eta_dot = q[:, 3:6], q[:, 9:12]
    R = fr.rotation_matrix(eta, sequence)
    W = fr.w_matrix(eta, sequence)
    dW = fr.w_partials(eta, sequence)
    J = np.asarray(vehicle.inertia)
    jr = vehicle.rotor_inertia
    thrust, moment, spin, spin_rate = rotor_wrench(vehicle, u, u_dot)
    omega = np.einsum("nij,nj->ni", W, eta_dot)
    e3 = np.array([0.0, 0.0, 1.0])
    torque = moment.copy()
    if gyroscopic:
        torque -= jr * np.cross(omega, e3) * spin[:, None]
    if rotor_acceleration:
        torque -= jr * spin_rate[:, None] * e3
    omega_dot = np.linalg.solve(J, (torque - np.cross(omega, omega @ J.T)).T).T
    w_dot = np.einsum("nkij,nk->nij", dW, eta_dot)
    eta_ddot = np.linalg.solve(W, (omega_dot - np.einsum("nij,nj->ni", w_dot, eta_dot))[..., None])[..., 0]
    p_ddot = (thrust / vehicle.mass)[:, None] * R[:, :, 2] - vehicle.gravity * e3
    return np.concatenate([q[:, 6:9], eta_dot, p_ddot, eta_ddot], axis=1)


# -- tests ----------------------------------------------------------------------------------------

N_VEHICLES = 6
N_STATES = 500  # per vehicle and option set: 6 x 4 x 500 = 12,000 states per sequence


@pytest.mark.parametrize("sequence", fr.SEQUENCES)
def test_rel_equals_ne_at_random_states(sequence):
    rng = np.random.default_rng([2024, fr.SEQUENCES.index(sequence)])
    worst, checked = 0.0, 0
    for _ in range(N_VEHICLES):
        veh = random_vehicle(rng)
        q = random_states(rng, N_STATES, sequence)
        u = rng.uniform(0.0, 900.0, (N_STATES, veh.n_rotors))
        u_dot = rng.uniform(-2000.0, 2000.0, (N_STATES, veh.n_rotors))
        results = {}
        for gyro in (True, False):
            for accel in (False, True):
                sims = simulators(veh, sequence, gyro, accel)
                ne = sims["ne"].derivative(q, u, u_dot)
                rel = sims["rel"].derivative(q, u, u_dot)
                assert np.isfinite(ne).all() and np.isfinite(rel).all()
                err = block_error(ne, rel)
                worst = max(worst, float(err.max()))
                checked += err.size
                results[gyro, accel] = rel
        # The options are live: each changes eta_ddot (Jr > 0 and random speeds).
        for a, b in [((True, False), (False, False)), ((True, True), (True, False))]:
            assert np.min(np.max(np.abs(results[a][:, 9:] - results[b][:, 9:]), axis=1)) > 0
    assert checked >= 10_000
    assert worst <= RTOL, f"{sequence}: worst block-relative N-E vs r-E-L difference {worst:.3e}"


@pytest.mark.parametrize("sequence", fr.SEQUENCES)
@pytest.mark.parametrize(("gyroscopic", "rotor_acceleration"), [(True, False), (False, False), (True, True)])
def test_models_match_an_independent_reference(sequence, gyroscopic, rotor_acceleration):
    rng = np.random.default_rng([7, fr.SEQUENCES.index(sequence), gyroscopic, rotor_acceleration])
    for _ in range(3):
        veh = random_vehicle(rng)
        q = random_states(rng, 300, sequence)
        u = rng.uniform(0.0, 900.0, (300, veh.n_rotors))
        u_dot = rng.uniform(-2000.0, 2000.0, (300, veh.n_rotors))
        ref = reference_derivative(veh, sequence, gyroscopic, rotor_acceleration, q, u, u_dot)
        sims = simulators(veh, sequence, gyroscopic, rotor_acceleration)
        for model in ("ne", "rel"):
            err = block_error(sims[model].derivative(q, u, u_dot), ref)
            assert err.max() <= RTOL, f"{model} vs numpy reference: {err.max():.3e}"
        # The literature model is not the same dynamics.
        el = sims["el"].derivative(q, u, u_dot)
        assert np.median(block_error(el, ref)) > 1e-3


@pytest.mark.parametrize("sequence", fr.SEQUENCES)
def test_unsigned_gyroscopic_sum_keeps_rel_equal_to_ne(sequence):
    """docs/design.md section 7: with ``gyroscopic_sum="unsigned"`` (``M_g`` and ``M_a`` from
    ``sum u_i``, the drag torque with its spins) N-E and r-E-L are still the same dynamics, both
    equal the numpy reference of that variant, and the variant differs from the signed one."""
    rng = np.random.default_rng([16, fr.SEQUENCES.index(sequence)])
    worst = 0.0
    for _ in range(3):
        signed = random_vehicle(rng)
        veh = signed.replace(gyroscopic_sum="unsigned")
        q = random_states(rng, 300, sequence)
        u = rng.uniform(0.0, 900.0, (300, veh.n_rotors))
        u_dot = rng.uniform(-2000.0, 2000.0, (300, veh.n_rotors))
        ref = reference_derivative(veh, sequence, True, True, q, u, u_dot)
        sims = simulators(veh, sequence, True, True)
        ne, rel = sims["ne"].derivative(q, u, u_dot), sims["rel"].derivative(q, u, u_dot)
        worst = max(worst, float(block_error(ne, rel).max()))
        for model, d in (("ne", ne), ("rel", rel)):
            err = block_error(d, ref)
            assert err.max() <= RTOL, f"unsigned {model} vs numpy reference: {err.max():.3e}"
        other = simulators(signed, sequence, True, True)["rel"].derivative(q, u, u_dot)
        if any(r.spin < 0 for r in veh.rotors):
            assert np.min(np.max(np.abs(other[:, 9:] - rel[:, 9:]), axis=1)) > 0
        else:  # all spins +1: the two sums are the same
            np.testing.assert_array_equal(other, rel)
    assert worst <= RTOL, f"{sequence}: unsigned N-E vs r-E-L {worst:.3e}"


@pytest.mark.parametrize("sequence", fr.SEQUENCES)
@pytest.mark.parametrize(("gyroscopic", "rotor_acceleration"), [(True, False), (False, False), (True, True)])
def test_el_differs_from_rel_by_the_generalized_force_error(sequence, gyroscopic, rotor_acceleration):
    """eta_ddot_EL - eta_ddot_rEL = J_R^-1 (I - W^T)(M + M_g) (paper eqs. 4 vs 31); the
    translational equations are the same."""
    rng = np.random.default_rng([11, fr.SEQUENCES.index(sequence), gyroscopic, rotor_acceleration])
    n = 1000
    worst = 0.0
    for _ in range(2):
        veh = random_vehicle(rng)
        q = random_states(rng, n, sequence)
        u = rng.uniform(0.0, 900.0, (n, veh.n_rotors))
        u_dot = rng.uniform(-2000.0, 2000.0, (n, veh.n_rotors))
        sims = simulators(veh, sequence, gyroscopic, rotor_acceleration)
        el = sims["el"].derivative(q, u, u_dot)
        rel = sims["rel"].derivative(q, u, u_dot)
        np.testing.assert_array_equal(el[:, :9], rel[:, :9])

        eta, eta_dot = q[:, 3:6], q[:, 9:12]
        W = fr.w_matrix(eta, sequence)
        omega = np.einsum("nij,nj->ni", W, eta_dot)
        spins = np.array([r.spin for r in veh.rotors], dtype=float)
        e3 = np.array([0.0, 0.0, 1.0])
        M = (u**2 @ veh.allocation_matrix.T)[:, 1:4]
        if gyroscopic:
            M = M - veh.rotor_inertia * np.cross(omega, e3) * (u @ spins)[:, None]
        if rotor_acceleration:
            M = M - veh.rotor_inertia * (u_dot @ spins)[:, None] * e3
        J = np.asarray(veh.inertia)
        J_R = np.einsum("nki,kl,nlj->nij", W, J, W)
        W_T = np.swapaxes(W, 1, 2)
        expected = np.linalg.solve(J_R, (M - np.einsum("nij,nj->ni", W_T, M))[..., None])[..., 0]
        got = el[:, 9:] - rel[:, 9:]
        scale = (
            np.max(np.abs(el[:, 9:]), axis=1) + np.max(np.abs(rel[:, 9:]), axis=1) + np.max(np.abs(expected), axis=1)
        )
        err = np.max(np.abs(got - expected), axis=1) / scale
        worst = max(worst, float(err.max()))
        # The difference is not round-off: it is of the size of eta_ddot itself.
        assert np.median(np.max(np.abs(expected), axis=1) / scale) > 1e-2
    assert worst <= RTOL, f"{sequence}: {worst:.3e}"


def test_el_equals_rel_only_where_w_is_identity():
    """For ``zyx`` at eta1 = eta2 = 0, W = I, and there (eta_dot = 0, so no Coriolis term) the
    literature model agrees with r-E-L and N-E. Another sequence at eta = 0 has
    W = [e_c, e_b, e_a], a permutation that is not I: there the models differ."""
    rng = np.random.default_rng(5)
    veh = random_vehicle(rng)
    q = np.zeros((50, 12))
    q[:, 5] = rng.uniform(-3, 3, 50)
    q[:, 6:9] = rng.uniform(-5, 5, (50, 3))
    u = rng.uniform(0.0, 900.0, (50, veh.n_rotors))
    for sequence in fr.SEQUENCES[:6]:
        sims = simulators(veh, sequence, True, False)
        el, rel, ne = (sims[m].derivative(q, u) for m in ("el", "rel", "ne"))
        assert block_error(rel, ne).max() <= RTOL
        if sequence == "zyx":
            np.testing.assert_array_equal(fr.w_matrix(q[:, 3:6], sequence), np.broadcast_to(np.eye(3), (50, 3, 3)))
            assert block_error(el, rel).max() <= RTOL
        else:
            assert not np.allclose(fr.w_matrix(q[0, 3:6], sequence), np.eye(3))
            assert block_error(el, rel).min() > 1e-3
