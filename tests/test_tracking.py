"""TTA (Eq. 14–15): proportional turn rate on the wrapped heading error, saturated; proportional acceleration."""
import numpy as np
import pytest

from gcs.guidance import tracking

RATE_MAX = np.radians(60.0)


def commands(heading, psi_tta, speed=5.0, v_tta=5.0, k_psi=0.5, k_v=2.0):
    u_psi, u_v = tracking.commands(np.array([heading]), np.array([speed]), np.array([psi_tta]), np.array([v_tta]),
                                   k_psi=k_psi, k_v=k_v, turn_rate_max_rad_s=RATE_MAX)
    return float(u_psi[0]), float(u_v[0])


def test_turn_rate_is_proportional_to_the_heading_error():
    assert commands(np.radians(30), np.radians(50))[0] == pytest.approx(0.5 * np.radians(20), abs=1e-12)
    assert commands(np.radians(50), np.radians(30))[0] == pytest.approx(-0.5 * np.radians(20), abs=1e-12)


def test_error_wraps_across_zero_350_to_10_turns_left_20():
    assert commands(np.radians(350), np.radians(10))[0] == pytest.approx(0.5 * np.radians(20), abs=1e-12)


def test_error_across_zero_wraps_10_to_350_turns_right_20():
    assert commands(np.radians(10), np.radians(350))[0] == pytest.approx(-0.5 * np.radians(20), abs=1e-12)


@pytest.mark.parametrize("psi_tta, expected", [(np.radians(170), RATE_MAX), (np.radians(190), -RATE_MAX)])
def test_turn_rate_saturates_at_the_airframe_limit(psi_tta, expected):
    assert commands(0.0, psi_tta, k_psi=2.0)[0] == pytest.approx(expected, abs=1e-12)


def test_speed_command_is_proportional_to_the_speed_error():
    assert commands(0.0, 0.0, speed=5.0, v_tta=12.0, k_v=2.0)[1] == pytest.approx(14.0)
    assert commands(0.0, 0.0, speed=5.0, v_tta=2.0, k_v=2.0)[1] == pytest.approx(-6.0)


def test_commands_are_elementwise_over_a_batch():
    rng = np.random.default_rng(4)
    h, s, p, v = rng.uniform(0, 2 * np.pi, (4, 3, 5))
    u_psi, u_v = tracking.commands(h, s, p, v, k_psi=2.0, k_v=1.0, turn_rate_max_rad_s=RATE_MAX)
    error = np.angle(np.exp(1j * (p - h)))                           # independent wrap to (−π, π]
    np.testing.assert_allclose(u_psi, np.clip(2.0 * error, -RATE_MAX, RATE_MAX), atol=1e-12)
    np.testing.assert_allclose(u_v, v - s, atol=1e-12)
    assert (np.abs(u_psi) <= RATE_MAX).all() and (np.abs(u_psi) == RATE_MAX).any()
