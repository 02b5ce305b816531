"""SCA (Sec. 4.2, Eq. 6–9) and the gains each scheme of Sec. 5 sets."""
import numpy as np
import pytest

from gcs.guidance import control
from gcs.guidance.control import Scheme

V_R, V_MIN, V_MAX, DT = 5.0, 2.0, 12.0, 0.1
TARGET = np.array([1000.0, 500.0])


def reference(desired, heading=0.0, has_nb=True, k_tfa=1.0, k_target=0.0, position=(0.0, 0.0)):
    """One vehicle at ``position`` flying ``heading``; returns (ψ̃, Ṽ) as floats."""
    p = np.array([position], dtype=float)
    to_target = TARGET - p
    bearing = np.mod(np.arctan2(to_target[:, 1], to_target[:, 0]), 2 * np.pi)
    psi, v = control.reference(p, np.array([heading]), np.array([desired], dtype=float), np.array([has_nb]),
                               to_target, bearing, np.array([k_tfa]), np.array([k_target]),
                               speed_ref_m_s=V_R, speed_min_m_s=V_MIN, speed_max_m_s=V_MAX, dt_s=DT)
    return float(psi[0]), float(v[0])


TARGET_BEARING = float(np.arctan2(500.0, 1000.0))


def test_no_neighbours_points_to_the_target_at_reference_speed():
    psi, v = reference(desired=(0.0, 30.0), has_nb=False, k_tfa=0.0, k_target=1.0)
    assert psi == pytest.approx(TARGET_BEARING, abs=1e-12)
    assert v == V_R


def test_no_neighbours_ignores_the_desired_point_even_with_tfa_gain():
    psi, v = reference(desired=(-3.0, -30.0), heading=4.0, has_nb=False, k_tfa=1.0, k_target=0.0)
    assert psi == pytest.approx(TARGET_BEARING, abs=1e-12)
    assert v == V_R


def test_neighbours_and_desired_ahead_follow_gamma_of_the_tfa_point():
    psi, v = reference(desired=(0.6, 0.8), heading=0.0)          # 53° off heading: ahead
    assert psi == pytest.approx(np.arctan2(0.8, 0.6), abs=1e-12)
    assert v == pytest.approx(1.0 / (2 * DT))


def test_gamma_blends_unit_vectors_with_both_gains():
    psi, _ = reference(desired=(0.0, 20.0), heading=1.0, k_tfa=2.0, k_target=1.0)
    unit_target = TARGET / np.linalg.norm(TARGET)
    gamma = 2.0 * np.array([0.0, 1.0]) + unit_target              # unit vectors, not raw offsets (Eq. 6)
    assert psi == pytest.approx(np.arctan2(gamma[1], gamma[0]), abs=1e-12)


def test_gamma_angle_is_wrapped_to_zero_two_pi():
    psi, _ = reference(desired=(1.0, -1.0), heading=-0.5 + 2 * np.pi)
    assert psi == pytest.approx(2 * np.pi - np.pi / 4, abs=1e-12)


def test_neighbours_and_desired_behind_point_to_the_target_at_minimum_speed():
    behind = (np.cos(np.radians(100)) * 30, np.sin(np.radians(100)) * 30)   # 100° from heading 0
    psi, v = reference(desired=behind, heading=0.0, k_tfa=1.0, k_target=1.0)
    assert psi == pytest.approx(TARGET_BEARING, abs=1e-12)
    assert v == V_MIN


def test_desired_exactly_ninety_degrees_off_heading_counts_as_ahead():
    psi, v = reference(desired=(0.0, 0.5), heading=0.0)
    assert psi == pytest.approx(np.pi / 2, abs=1e-12)
    assert v == pytest.approx(0.5 / (2 * DT))


def test_ahead_test_wraps_the_heading_difference():
    psi, _ = reference(desired=(1.0, -0.1), heading=np.radians(350))   # 350° vs −5.7°: 4.3° apart
    assert psi == pytest.approx(np.mod(np.arctan2(-0.1, 1.0), 2 * np.pi), abs=1e-12)


@pytest.mark.parametrize("gap, expected", [(0.3, V_MIN), (1.0, 5.0), (10.0, V_MAX)])
def test_follower_speed_is_gap_over_two_dt_clipped(gap, expected):
    _, v = reference(desired=(gap, 0.0), heading=0.0)
    assert v == pytest.approx(expected)


def test_desired_point_on_the_vehicle_keeps_heading_and_is_finite():
    psi, v = reference(desired=(0.0, 0.0), heading=1.25)
    assert psi == 1.25 and v == V_MIN


@pytest.mark.parametrize("scheme", [Scheme.FIXED_LEADER, Scheme.FREE_LEADER])
def test_leader_follower_gains_leader_target_only_follower_tfa_only(scheme):
    k_tfa, k_target = control.gains(scheme, np.array([False, True, True]), 1.5, 0.7)
    np.testing.assert_array_equal(k_tfa, [0.0, 1.5, 1.5])
    np.testing.assert_array_equal(k_target, [0.7, 0.0, 0.0])


def test_no_leader_gains_are_both_non_zero_for_everyone():
    k_tfa, k_target = control.gains(Scheme.NO_LEADER, np.array([False, True, True]), 1.5, 0.7)
    np.testing.assert_array_equal(k_tfa, [1.5, 1.5, 1.5])
    np.testing.assert_array_equal(k_target, [0.7, 0.7, 0.7])


def test_gains_keep_the_batch_shape():
    has = np.random.default_rng(0).random((4, 6)) < 0.5
    for scheme in Scheme:
        k_tfa, k_target = control.gains(scheme, has, 1.0, 1.0)
        assert k_tfa.shape == k_target.shape == (4, 6)
