"""gcs.geodesy: ArduPilot's flat-earth offsets and PX4's azimuthal-equidistant projection."""
import numpy as np
from hypothesis import given, strategies as st

from gcs import geodesy

REF = (-35.363261, 149.165230)


def test_ardupilot_scaling_factor_is_one_e7_degree_of_6378100_m():
    assert np.isclose(geodesy.LOCATION_SCALING_FACTOR_M, 1e-7 * np.pi / 180 * 6378100.0)


def test_ardupilot_one_microdegree_north_is_k_times_ten():
    north, east = geodesy.ardupilot_ne_from_latlon(REF[0] + 1e-6, REF[1], *REF)
    assert np.isclose(north, 10 * geodesy.LOCATION_SCALING_FACTOR_M) and east == 0


def test_ardupilot_east_uses_cosine_of_mean_latitude():
    lat, lon = geodesy.ardupilot_latlon_from_ne(*REF, 0.0, 1000.0)
    _, east = geodesy.ardupilot_ne_from_latlon(lat, lon, *REF)
    assert np.isclose(east, 1000.0, atol=1e-6)
    assert np.isclose((lon - REF[1]) * 1e7 * geodesy.LOCATION_SCALING_FACTOR_M * np.cos(np.radians(REF[0])),
                      1000.0, rtol=1e-9)


def test_longitude_difference_wraps_at_180():
    _, east = geodesy.ardupilot_ne_from_latlon(0.0, -179.9999, 0.0, 179.9999)
    assert np.isclose(east, 0.0002 * 1e7 * geodesy.LOCATION_SCALING_FACTOR_M)


@given(st.floats(-5000, 5000), st.floats(-5000, 5000))
def test_round_trip_both_flavours(north_m, east_m):
    for to_ne, to_ll in geodesy.PROJECTIONS.values():
        lat, lon = to_ll(*REF, north_m, east_m)
        n, e = to_ne(lat, lon, *REF)
        assert np.allclose((n, e), (north_m, east_m), atol=1e-3)


def test_flavours_differ_by_about_a_metre_per_km():
    n_ap, _ = geodesy.ardupilot_ne_from_latlon(REF[0] + 0.01, REF[1], *REF)
    n_px4, _ = geodesy.px4_ne_from_latlon(REF[0] + 0.01, REF[1], *REF)
    assert 0.5 < (n_ap - n_px4) / n_ap * 1000 < 1.5


def test_vectorised_over_vehicles():
    north = np.array([0.0, 100.0, -250.0])
    east = np.array([10.0, 0.0, 300.0])
    lat, lon = geodesy.ardupilot_latlon_from_ne(*REF, north, east)
    assert lat.shape == (3,) and np.allclose(geodesy.ardupilot_ne_from_latlon(lat, lon, *REF), (north, east))


@given(st.floats(-89.0, 89.0), st.floats(-180.0, 180.0), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))
def test_one_point_path_equals_the_vectorised_formula(ref_lat, ref_lon, dlat, dlon):
    lat, lon = ref_lat + dlat, ref_lon + dlon
    one = geodesy.ardupilot_ne_from_latlon_one(lat, lon, ref_lat, ref_lon)
    np.testing.assert_allclose(one, geodesy.ardupilot_ne_from_latlon(lat, lon, ref_lat, ref_lon), rtol=1e-12, atol=1e-9)
