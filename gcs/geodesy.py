"""Local North/East offsets ↔ latitude/longitude, exactly as the autopilots compute them.

Two flavours, because a ground station and a simulator must agree with the autopilot they talk to:

* ArduPilot (``libraries/AP_Common/Location.cpp``): a flat-earth scaling,
  North = Δlat·k, East = Δlon·k·cos(mean latitude), with k = 0.011131884502145034 m per 1e-7° (the
  Earth radius 6 378 100 m), Δlon wrapped to ±180°, the cosine floored at 0.01.
* PX4 (``src/lib/geo/geo.h``): an azimuthal-equidistant projection about the reference point with
  R = 6 371 000 m.

All functions are pure and vectorised: arrays broadcast, degrees and metres in, degrees and metres out.
"""
import math

import numpy as np

LOCATION_SCALING_FACTOR_M = 0.011131884502145034   # metres per 1e-7 degree of latitude (ArduPilot)
PX4_EARTH_RADIUS_M = 6371000.0


def _longitude_scale(lat_deg):
    """ArduPilot's cos(latitude), floored at 0.01 (near the poles)."""
    return np.clip(np.cos(np.radians(lat_deg)), 0.01, 1.0)


def _wrap_180(deg):
    return np.mod(np.asarray(deg, dtype=float) + 180.0, 360.0) - 180.0


def ardupilot_ne_from_latlon(lat_deg, lon_deg, ref_lat_deg, ref_lon_deg):
    """(North, East) in m of a point from the reference (ArduPilot ``Location::get_distance_NE``)."""
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    north = (lat - ref_lat_deg) * 1e7 * LOCATION_SCALING_FACTOR_M
    east = (_wrap_180(lon - ref_lon_deg) * 1e7 * LOCATION_SCALING_FACTOR_M
            * _longitude_scale(0.5 * (lat + ref_lat_deg)))
    return north, east


def ardupilot_ne_from_latlon_one(lat_deg: float, lon_deg: float, ref_lat_deg: float, ref_lon_deg: float):
    """``ardupilot_ne_from_latlon`` for one point in plain floats (per telemetry message: no numpy calls)."""
    k = 1e7 * LOCATION_SCALING_FACTOR_M
    scale = min(max(math.cos(math.radians(0.5 * (lat_deg + ref_lat_deg))), 0.01), 1.0)
    return (lat_deg - ref_lat_deg) * k, ((lon_deg - ref_lon_deg + 180.0) % 360.0 - 180.0) * k * scale


def ardupilot_latlon_from_ne(ref_lat_deg, ref_lon_deg, north_m, east_m):
    """(lat, lon) in degrees of a point North/East m from the reference (``Location::offset_latlng``)."""
    dlat = np.asarray(north_m, dtype=float) / LOCATION_SCALING_FACTOR_M * 1e-7
    dlon = (np.asarray(east_m, dtype=float) / LOCATION_SCALING_FACTOR_M * 1e-7
            / _longitude_scale(ref_lat_deg + 0.5 * dlat))
    return np.clip(ref_lat_deg + dlat, -90.0, 90.0), _wrap_180(ref_lon_deg + dlon)


def px4_ne_from_latlon(lat_deg, lon_deg, ref_lat_deg, ref_lon_deg):
    """(North, East) in m: PX4 ``MapProjection::project`` (azimuthal equidistant, R = 6 371 000 m)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    ref_lat, ref_lon = np.radians(ref_lat_deg), np.radians(ref_lon_deg)
    cos_d_lon = np.cos(lon - ref_lon)
    arg = np.clip(np.sin(ref_lat) * np.sin(lat) + np.cos(ref_lat) * np.cos(lat) * cos_d_lon, -1.0, 1.0)
    c = np.arccos(arg)
    k = np.where(np.abs(c) > 1e-12, c / np.where(np.abs(c) > 1e-12, np.sin(c), 1.0), 1.0)
    north = k * (np.cos(ref_lat) * np.sin(lat) - np.sin(ref_lat) * np.cos(lat) * cos_d_lon) * PX4_EARTH_RADIUS_M
    east = k * np.cos(lat) * np.sin(lon - ref_lon) * PX4_EARTH_RADIUS_M
    return north, east


def px4_latlon_from_ne(ref_lat_deg, ref_lon_deg, north_m, east_m):
    """(lat, lon) in degrees: PX4 ``MapProjection::reproject``."""
    x = np.asarray(north_m, dtype=float) / PX4_EARTH_RADIUS_M
    y = np.asarray(east_m, dtype=float) / PX4_EARTH_RADIUS_M
    ref_lat, ref_lon = np.radians(ref_lat_deg), np.radians(ref_lon_deg)
    c = np.hypot(x, y)
    safe_c = np.where(c > 0, c, 1.0)
    sin_c, cos_c = np.sin(c), np.cos(c)
    lat = np.where(c > 0, np.arcsin(np.clip(cos_c * np.sin(ref_lat) + x * sin_c * np.cos(ref_lat) / safe_c,
                                            -1.0, 1.0)), ref_lat)
    lon = np.where(c > 0, ref_lon + np.arctan2(y * sin_c, c * np.cos(ref_lat) * cos_c
                                               - x * np.sin(ref_lat) * sin_c), ref_lon)
    return np.degrees(lat), _wrap_180(np.degrees(lon))


PROJECTIONS = {
    "ardupilot": (ardupilot_ne_from_latlon, ardupilot_latlon_from_ne),
    "px4": (px4_ne_from_latlon, px4_latlon_from_ne),
}
