"""When a plane may take off: its departure path clear of every vehicle nobody steers around it.

A plane's take-off is not steered: ArduPlane's TAKEOFF mode flies it straight on its heading (wings level
below TKOFF_LVL_ALT, then on toward a loiter point TKOFF_DIST ahead) until the bridge has it in GUIDED. The
guidance avoids such a plane along its nose, at no less than the cruise speed, for the ghost horizon
(``gcs.study.formation.from_telemetry``); its departure path is that segment, as long as the take-off lasts
if longer (its climb to the formation altitude and the mode change), and the circle TAKEOFF flies at its end
(ArduPlane circles a loiter point TKOFF_DIST ahead of the launch once there): a disc, its *loiter*. The planes
the guidance steers keep out of both; what it cannot steer (vehicles parked on the ground or climbing, hovering
copters, planes still in their own take-off) must be out of them before the plane goes. Each of those is a
segment too, with its loiter if it is a plane in its take-off: where it may be over the same horizon (parked:
its point; another unsteered plane: its own departure path and loiter). A departure is clear when no such area
comes within ``clearance_m`` of the plane's: two planes taking off side by side on straight paths that never
meet may still circle loiter points closer than their loiters' width.

The paper has no launch (its vehicles start in the air); the rule is this bridge's (docs/bridge.md).
"""
import numpy as np

PARKED_M_S = 1.0          # slower than this a vehicle is parked, climbing or hovering: its segment is its point


def paths(position_m, heading_rad, speed_m_s, along_nose, speed_min_m_s, horizon_s) -> np.ndarray:
    """Each vehicle's segment (N, 2, 2) over horizon_s (scalar or (N,)): along its nose at no less than
    speed_min_m_s (scalar or (N,)) where ``along_nose`` (N,) (a plane taking off or about to), else along its
    velocity (a parked or hovering vehicle: its point)."""
    p = np.asarray(position_m, dtype=float)
    nose = np.asarray(along_nose, dtype=bool)
    speed = np.nan_to_num(np.asarray(speed_m_s, dtype=float))
    speed = np.where(nose, np.maximum(speed, speed_min_m_s), speed)
    heading = np.nan_to_num(np.asarray(heading_rad, dtype=float))
    end = p + (speed * horizon_s)[:, None] * np.stack((np.cos(heading), np.sin(heading)), axis=-1)
    return np.stack((p, end), axis=1)


def segment_distance_m(a, b) -> np.ndarray:
    """Smallest distance between segments a (..., 2, 2) and b (..., 2, 2) (endpoints, x/y), broadcast."""
    a0, a1, b0, b1 = a[..., 0, :], a[..., 1, :], b[..., 0, :], b[..., 1, :]
    ends = np.stack((_point_segment(a0, b0, b1), _point_segment(a1, b0, b1),
                     _point_segment(b0, a0, a1), _point_segment(b1, a0, a1)))
    return np.where(_cross(a0, a1, b0, b1), 0.0, ends.min(axis=0))


def _point_segment(p, s0, s1):
    d = s1 - s0
    dd = (d * d).sum(axis=-1)
    t = np.clip(((p - s0) * d).sum(axis=-1) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - (s0 + t[..., None] * d), axis=-1)


def _cross(a0, a1, b0, b1):
    """Whether the segments properly intersect (touching ends count through the end distances)."""
    def side(o, p, q):
        return np.sign((p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0]))
    return (side(a0, a1, b0) * side(a0, a1, b1) < 0) & (side(b0, b1, a0) * side(b0, b1, a1) < 0)


def area_distance_m(a, b, loiter_a=None, loiter_b=None) -> np.ndarray:
    """Smallest distance between two areas, each a segment (..., 2, 2) and a disc (centre (..., 2), radius
    (...)) or none (None, or a NaN centre: the segment alone), broadcast."""
    def disc(loiter):
        return (None, None) if loiter is None else tuple(np.asarray(x, dtype=float) for x in loiter)

    (ca, ra), (cb, rb) = disc(loiter_a), disc(loiter_b)
    gaps = [segment_distance_m(a, b)]
    if ca is not None:
        gaps.append(_point_segment(ca, b[..., 0, :], b[..., 1, :]) - ra)
    if cb is not None:
        gaps.append(_point_segment(cb, a[..., 0, :], a[..., 1, :]) - rb)
    if ca is not None and cb is not None:
        gaps.append(np.linalg.norm(ca - cb, axis=-1) - ra - rb)
    gaps = np.broadcast_arrays(*gaps)
    return np.maximum(np.fmin.reduce(gaps), 0.0)     # fmin: a NaN disc (none) leaves the others


def blockers(k: int, segments, watched, clearance_m: float, loiters=None) -> np.ndarray:
    """The indices of the ``watched`` (N,) vehicles (not k) whose area comes within clearance_m of vehicle k's
    (segments (N, 2, 2), ``paths``; loiters: (centres (N, 2), radii (N,)), NaN where a vehicle has none, or
    None: no loiters); none: k may take off."""
    seg = np.asarray(segments, dtype=float)
    others = np.asarray(watched, dtype=bool).copy()
    others[k] = False
    others &= np.isfinite(seg).all(axis=(1, 2))
    mine = None if loiters is None else (loiters[0][k], loiters[1][k])
    near = area_distance_m(seg[k][None], seg, mine, loiters) <= clearance_m
    return np.flatnonzero(others & near)
