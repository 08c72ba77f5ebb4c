import numpy as np
import pytest

from skydodge.config import validate
from skydodge.errors import ConfigError
from skydodge.geometry import GRAVITY, wrap_angle
from skydodge.sim.ownship import AirframeConfig, KinematicOwnship, bank_command


def fly(model, heading_ref, bank_ref, seconds, dt=0.1):
    for _ in range(round(seconds / dt)):
        model.step(heading_ref, bank_ref, dt)


def test_steady_turn_rate_is_g_tan_phi_over_v():
    model = KinematicOwnship()
    speeds = np.array([18.0, 25.0, 35.0])
    model.reset(np.zeros((3, 3)) - [0, 0, 300], np.zeros(3), speeds)
    bank = np.radians(30.0)
    # A reference far round the circle keeps the bank saturated at φ_ref.
    fly(model, np.full(3, np.pi - 0.01), np.full(3, bank), 6.0)
    np.testing.assert_allclose(model.state.roll, bank, atol=1e-5)
    start = model.state.yaw.copy()
    fly(model, start + 2.0, np.full(3, bank), 1.0)  # keep chasing a heading far ahead
    rate = wrap_angle(model.state.yaw - start) / 1.0
    np.testing.assert_allclose(rate, GRAVITY * np.tan(bank) / speeds, rtol=1e-4)


def test_turn_circle_radius_matches_closed_form():
    model = KinematicOwnship(AirframeConfig(substep=0.005))
    model.reset(np.array([[0.0, 0.0, -300.0]]), 0.0, 25.0)
    bank = np.radians(30.0)
    positions = []
    for _ in range(600):  # chase a heading that is always 90° ahead: a steady circle
        model.step(model.state.yaw + np.pi / 2, np.array([bank]), 0.05)
        positions.append(model.state.position[0, :2].copy())
    x, y = np.array(positions[100:]).T
    # Algebraic circle fit: x² + y² = 2 a x + 2 b y + c.
    (a, b, c), *_ = np.linalg.lstsq(
        np.column_stack([2 * x, 2 * y, np.ones_like(x)]), x**2 + y**2, rcond=None
    )
    radius = np.sqrt(c + a**2 + b**2)
    assert radius == pytest.approx(25.0**2 / (GRAVITY * np.tan(bank)), rel=0.005)


def test_roll_response_is_first_order_with_rate_limit():
    cfg = AirframeConfig(max_roll_rate_deg=1000.0)
    model = KinematicOwnship(cfg)
    model.reset(np.array([[0.0, 0.0, -300.0]]), 0.0, 25.0)
    target = np.radians(20.0)
    model.step(np.array([np.pi / 2]), np.array([target]), cfg.roll_time_constant)
    # After one time constant a first-order system covers 1 − e⁻¹ of the step.
    assert model.state.roll[0] == pytest.approx(target * (1 - np.exp(-1)), rel=0.03)

    slow = KinematicOwnship(AirframeConfig(max_roll_rate_deg=10.0))
    slow.reset(np.array([[0.0, 0.0, -300.0]]), 0.0, 25.0)
    slow.step(np.array([np.pi / 2]), np.array([np.radians(30.0)]), 1.0)
    assert np.degrees(slow.state.roll[0]) == pytest.approx(10.0, abs=0.01)


def test_bank_is_limited_by_reference_and_airframe():
    heading = np.zeros(3)
    command = bank_command(heading, np.full(3, 1.0), np.array([0.1, 0.3, 2.0]), 2.0, np.radians(35))
    np.testing.assert_allclose(command, [0.1, 0.3, np.radians(35)])
    assert bank_command(np.array([0.0]), np.array([-1.0]), np.array([0.2]), 2.0, 1.0)[0] == -0.2
    # Only the magnitude of φ_ref matters; the heading error chooses the direction.
    assert bank_command(np.array([0.0]), np.array([1.0]), np.array([-0.2]), 2.0, 1.0)[0] == 0.2


def test_heading_step_settles_without_overshoot_and_holds_altitude():
    model = KinematicOwnship()
    model.reset(np.array([[0.0, 0.0, -300.0]]), 0.0, 25.0)
    target = np.radians(60.0)
    headings = []
    for _ in range(300):
        model.step(np.array([target]), np.array([np.radians(30)]), 0.1)
        headings.append(model.state.yaw[0])
    assert max(headings) <= target + np.radians(0.5)
    assert headings[-1] == pytest.approx(target, abs=np.radians(0.1))
    assert -model.state.position[0, 2] == pytest.approx(300.0, abs=1e-6)


def test_altitude_and_airspeed_holds_return_to_reference():
    model = KinematicOwnship()
    model.reset(np.array([[0.0, 0.0, -300.0]]), 0.0, 25.0)
    model.state.position[0, 2] = -280.0  # knocked 20 m low
    model.state.airspeed[0] = 20.0
    fly(model, np.zeros(1), np.zeros(1), 40.0)
    assert -model.state.position[0, 2] == pytest.approx(300.0, abs=0.1)
    assert model.state.airspeed[0] == pytest.approx(25.0, abs=0.1)


def test_straight_flight_is_exact():
    model = KinematicOwnship()
    model.reset(np.array([[10.0, 20.0, -300.0]]), np.radians(30), 25.0)
    fly(model, np.array([np.radians(30)]), np.zeros(1), 10.0)
    expected = [10 + 250 * np.cos(np.radians(30)), 20 + 250 * np.sin(np.radians(30)), -300]
    np.testing.assert_allclose(model.state.position[0], expected, atol=1e-9)


def test_invalid_airframe_config_is_a_clear_error():
    with pytest.raises(ConfigError, match="max_bank_deg"):
        validate(AirframeConfig, {"max_bank_deg": 95}, "test.toml")
    with pytest.raises(ConfigError, match="max_climb_rate"):
        validate(AirframeConfig, {"airspeed": 3.0}, "test.toml")
    with pytest.raises(ConfigError, match="bank_limit"):
        validate(AirframeConfig, {"bank_limit": 3.0}, "test.toml")
