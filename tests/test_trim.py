"""fastrotor.trim: steady hover, climb, forward flight and level turn by Newton on the exact
Jacobian (Rust), checked by flying them."""

from __future__ import annotations

import numpy as np
import pytest

import fastrotor as fr

DRAG = fr.Drag(linear=(0.05, 0.05, 0.08), parasitic=(0.02, 0.02, 0.03), rotor=(2e-5, 1e-5))


@pytest.mark.parametrize("model", ["ne", "el", "rel"])
@pytest.mark.parametrize(
    ("velocity", "yaw_rate"),
    [((0.0, 0.0, 0.0), 0.0), ((0.0, 0.0, 1.5), 0.0), ((4.0, -1.0, 0.0), 0.0), ((3.0, 0.0, 0.0), 0.4)],
)
def test_trim_is_steady(model: str, velocity: tuple[float, ...], yaw_rate: float) -> None:
    veh = fr.Vehicle.preset("paper").replace(drag=DRAG)
    t = fr.trim(veh, velocity=velocity, yaw_rate=yaw_rate, model=model, scheme="ode4")
    assert t.q.shape == (12,) and t.rotor_speeds.shape == (4,)
    assert t.residual <= 1e-10
    np.testing.assert_array_equal(t.q[6:9], velocity)
    assert t.q[11] == yaw_rate
    # Flown open loop for 1 s at the trim speeds: speed, tilt and yaw rate hold.
    q = t.simulator.rollout(t.q, np.tile(t.rotor_speeds, (100, 1)), steps=100)
    assert abs(np.linalg.norm(q[-1, 6:9]) - np.linalg.norm(velocity)) < 1e-6
    np.testing.assert_allclose(q[-1, 3:5], t.q[3:5], atol=1e-6)
    np.testing.assert_allclose(q[-1, 9:12], t.q[9:12], atol=1e-6)


def test_hover_is_the_hover_speed_and_forward_flight_tilts() -> None:
    veh = fr.Vehicle.preset("paper")
    hover = fr.trim(veh)
    np.testing.assert_allclose(hover.rotor_speeds, veh.hover_speed, rtol=1e-12)
    np.testing.assert_array_equal(hover.q, np.zeros(12))
    fast = fr.trim(veh.replace(drag=DRAG), velocity=(5.0, 0.0, 0.0))
    assert fast.q[4] > 0.01  # pitched forward against the drag
    assert (fast.rotor_speeds**2).sum() > (hover.rotor_speeds**2).sum()


def test_no_trim_is_a_clear_error() -> None:
    veh = fr.Vehicle.preset("paper").replace(drag=DRAG, motor=fr.Motor(time_constant=0.03, speed_max=700.0))
    with pytest.raises(ValueError, match=r"velocity.*700"):
        fr.trim(veh, velocity=(0.0, 0.0, 60.0))
    with pytest.raises(ValueError, match="velocity"):
        fr.trim(veh, velocity=(1.0, 2.0))
    with pytest.raises(ValueError, match="yaw_rate"):
        fr.trim(veh, velocity=(1.0, 0.0, 0.0), yaw_rate=0.3, sequence="xyz")
    line = fr.Vehicle.preset("paper").replace(
        rotors=tuple(fr.Rotor(position=(-0.3 + 0.2 * i, 0.0, 0.0), spin=1 if i % 2 == 0 else -1) for i in range(4))
    )
    with pytest.raises(ValueError, match="allocation"):
        fr.trim(line)


@pytest.mark.parametrize("sequence", ["zxz", "zyz", "xyx"])
def test_proper_euler_level_flight_is_singular_by_name(sequence: str) -> None:
    """Proper Euler angles put their singularity at eta2 = 0, the level attitude: hover and a
    vertical climb have no trim in them, an error naming the sequence and the singularity; a
    tilted condition (forward flight against the drag) trims."""
    veh = fr.Vehicle.preset("paper")
    for velocity in [(0.0, 0.0, 0.0), (0.0, 0.0, 1.0)]:
        with pytest.raises(ValueError, match=rf"sequence.*{sequence}.*singular"):
            fr.trim(veh, velocity=velocity, sequence=sequence)
    if sequence[0] == "z":
        t = fr.trim(veh.replace(drag=DRAG), velocity=(4.0, 0.0, 0.0), sequence=sequence)
        assert t.residual <= 1e-10
        assert abs(t.q[4]) > 0.05  # tilted, away from the singularity
