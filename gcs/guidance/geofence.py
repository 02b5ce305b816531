"""Keep-in geofence: no heading setpoint leads a vehicle out of a polygon (a departure from the paper).

The paper flies in an open plane; it has no boundary. An ArduPilot user knows the keep-in area as a FENCE
inclusion polygon. This module adds one as a filter on the guidance's setpoints, after the CAA (Eq. 12–13)
and before the tracking law (Eq. 14–15), for the offline simulator and the live bridge alike.

The rule is Eq. 12's escape law with the fence edge as the obstacle surface and the margin as d_safety.
For every edge k whose distance d_k from the vehicle is below the margin M, the heading must lie within

    β_k = (π/2)·d_k/M                                                                     (fence)

of u_k, the direction from the edge's nearest point to the vehicle (inward): at the band's inner edge
(d_k = M) any heading parallel to or away from the edge passes; at the edge itself only straight inward.
A setpoint that passes every such cone is untouched (so a fence far away changes nothing); one that does not
becomes the nearest heading that passes them all (an end of one of the cones; nearest to the vehicle's own
heading while that points out of the cones, so that the short turn to it never sweeps through the outward
direction). Why a cone that narrows with
depth, not just "no component toward the edge": a vehicle turning at ψ̇_max from a setpoint straight at the
edge still closes in by up to a turn radius V/ψ̇_max while it turns; the narrowing cone turns it further away
the deeper it gets, so it settles back at the margin instead of at whatever depth the turn ended.

Corners: where two edges' cones do not overlap (deep in a corner, d_1 + d_2 small), no heading passes both; the
vehicle then heads along Σ (1 − d_k/M)·u_k, away from every near edge, the nearer ones counting more.
A vehicle outside the fence (a disturbance, or a start outside it) heads straight for the nearest point of
the boundary. Speeds are never changed.

Shapes: positions (..., N, 2) m in the ENU frame, headings (..., N) rad counter-clockwise from East; the
polygon (V, 2) m, counter-clockwise. Vectorised over vehicles, leading batch axes and edges; no loops.
"""
from typing import NamedTuple

import numpy as np

from .angles import norm, wrap_2pi, wrap_pi

_ON_EDGE_M = 1e-9        # nearer than this to the boundary: use the edge's inward normal as u_k
_CONE_TOLERANCE_RAD = 1e-9


class Fence(NamedTuple):
    """A keep-in polygon: vertices (V, 2) m ENU, counter-clockwise, and the margin band's width M in m."""

    polygon_m: np.ndarray
    margin_m: float


def default_margin_m(speed_max_m_s: float, turn_rate_max_rad_s: float) -> float:
    """2·V_max/ψ̇_max in m: twice the tightest turn radius at full speed, room to turn away from the edge."""
    return 2.0 * speed_max_m_s / turn_rate_max_rad_s


def signed_area_m2(polygon_m) -> float:
    """Shoelace area of a polygon (V, 2) in m²: positive when its vertices run counter-clockwise."""
    p = np.asarray(polygon_m, dtype=float)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def counter_clockwise(polygon_m) -> np.ndarray:
    """The polygon's vertices (V, 2) as a float array in counter-clockwise order."""
    p = np.asarray(polygon_m, dtype=float)
    return p if signed_area_m2(p) >= 0.0 else p[::-1].copy()


def _cross(a, b):
    """z of the cross product of 2-D vectors (..., 2) → (...), m² for vectors in m."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def crossing_edges(polygon_m):
    """Pairs of edges (i, j), i < j, that touch or cross though they are not neighbours, or that are neighbours
    folding back over each other: empty for a simple polygon. Edge i runs from vertex i to vertex i + 1.
    polygon (V, 2) m → int array (K, 2)."""
    a = np.asarray(polygon_m, dtype=float)
    b = np.roll(a, -1, axis=0)
    d = b - a
    v = len(a)
    i, j = np.triu_indices(v, 1)
    o1 = _cross(d[i], a[j] - a[i])
    o2 = _cross(d[i], b[j] - a[i])
    o3 = _cross(d[j], a[i] - a[j])
    o4 = _cross(d[j], b[i] - a[j])
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)

    def on(p, s0, s1, o):
        """Whether point p lies on segment s0 s1 (o: their cross product, 0 when collinear) → bool (K,)."""
        return (o == 0) & (np.minimum(s0, s1) <= p).all(-1) & (p <= np.maximum(s0, s1)).all(-1)

    touch = on(a[j], a[i], b[i], o1) | on(b[j], a[i], b[i], o2) | on(a[i], a[j], b[j], o3) | on(b[i], a[j], b[j], o4)
    neighbours = (j == i + 1) | ((i == 0) & (j == v - 1))
    # neighbours share a vertex; they fail only when collinear and running back over each other
    folded = (_cross(d[i], d[j]) == 0) & ((d[i] * d[j]).sum(-1) < 0)
    bad = np.where(neighbours, folded, proper | touch)
    return np.stack((i[bad], j[bad]), axis=-1)


def _edges(position_m, polygon_m):
    """Per edge of a counter-clockwise polygon (V, 2) m: distance (..., N, V) m from each vehicle (..., N, 2) m to
    the edge's nearest point, and the unit direction (..., N, V, 2) from that point to the vehicle (the edge's
    inward normal where the vehicle is on it)."""
    a = polygon_m
    d = np.concatenate((a[1:], a[:1])) - a                                   # (V, 2)
    rel = position_m[..., None, :] - a                                       # (..., N, V, 2)
    t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    offset = rel - t[..., None] * d                                          # nearest point → vehicle
    distance = norm(offset)
    inward_normal = np.stack((-d[:, 1], d[:, 0]), axis=-1) / norm(d)[:, None]   # left of a CCW edge
    safe = np.where(distance[..., None] > _ON_EDGE_M, distance[..., None], 1.0)
    direction = np.where(distance[..., None] > _ON_EDGE_M, offset / safe, inward_normal)
    return distance, direction


def inside(position_m, polygon_m):
    """Whether each point (..., 2) m lies inside the polygon (V, 2) m (even-odd rule) → bool (...)."""
    position_m = np.asarray(position_m, dtype=float)
    a = np.asarray(polygon_m, dtype=float)
    b = np.concatenate((a[1:], a[:1]))
    x, y = position_m[..., None, 0], position_m[..., None, 1]
    straddles = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.sum(straddles & (x < x_cross), axis=-1) % 2) == 1


def signed_distance_m(position_m, polygon_m):
    """Distance from each point (..., 2) to the polygon's boundary in m, positive inside, negative outside."""
    p = np.asarray(position_m, dtype=float)
    polygon = np.asarray(polygon_m, dtype=float)
    distance, _ = _edges(p[..., None, :], polygon)
    d = distance[..., 0, :].min(axis=-1)
    return np.where(inside(p, polygon), d, -d)


def nearest_boundary_m(position_m, polygon_m):
    """The nearest point (..., 2) m of the polygon's boundary to each point (..., 2) m."""
    p = np.asarray(position_m, dtype=float)
    distance, direction = _edges(p[..., None, :], np.asarray(polygon_m, dtype=float))
    nearest = np.argmin(distance[..., 0, :], axis=-1)[..., None]
    d = np.take_along_axis(distance[..., 0, :], nearest, axis=-1)
    return p - d * np.take_along_axis(direction[..., 0, :, :], nearest[..., None], axis=-2)[..., 0, :]


def keep_in(position_m, heading_rad, psi_setpoint, fence: Fence):
    """The heading setpoints (..., N) rad, [0, 2π), with the fence rule of the module docstring applied.

    position_m (..., N, 2) m; heading_rad (..., N) rad, the current ψ (which cone end to turn to while it
    points out of the cones, and the side when a setpoint points straight out); psi_setpoint (..., N) rad, ψ^TTA
    from the guidance; fence: counter-clockwise polygon and margin (``Scenario.fence``).
    """
    polygon, margin = fence.polygon_m, fence.margin_m
    distance, direction = _edges(position_m, polygon)                        # (..., N, V), (..., N, V, 2)
    active = distance < margin
    is_inside = inside(position_m, polygon)
    psi_sp = np.asarray(psi_setpoint, dtype=float)
    if not active.any() and is_inside.all():                                 # nobody near the fence
        return wrap_2pi(psi_sp)
    u = np.arctan2(direction[..., 1], direction[..., 0])                     # inward direction of each edge
    beta = np.where(active, 0.5 * np.pi * distance / margin, np.pi)          # (fence); π: no constraint

    ends = np.concatenate((u + beta, u - beta), axis=-1)                     # (..., N, 2V)
    candidates = np.concatenate((psi_sp[..., None], heading_rad[..., None], ends), axis=-1)
    off = np.abs(wrap_pi(candidates[..., :, None] - u[..., None, :]))        # (..., N, 2 + 2V, V)
    passes = np.all(off <= beta[..., None, :] + _CONE_TOLERANCE_RAD, axis=-1)
    ok, heading_ok = passes[..., 0], passes[..., 1]
    # The replacement is the cone end nearest to the setpoint, or, while the vehicle itself points out of the
    # cones, nearest to its heading: the short turn to it never sweeps through the outward direction. Ties
    # (a setpoint straight out) turn the way the vehicle already points.
    ref = np.where(heading_ok, psi_sp, heading_rad)
    turn = wrap_pi(ends - ref[..., None])
    same_side = np.sign(turn) == np.sign(wrap_pi(heading_rad - ref))[..., None]
    gap = np.where(passes[..., 2:] & np.concatenate((active, active), axis=-1), np.abs(turn) - 1e-6 * same_side,
                   np.inf)
    best = np.argmin(gap, axis=-1)[..., None]
    nearest_end = np.take_along_axis(ends, best, axis=-1)[..., 0]
    found = np.isfinite(np.take_along_axis(gap, best, axis=-1)[..., 0])

    weight = np.where(active, 1.0 - distance / margin, 0.0)[..., None]
    away = (weight * direction).sum(axis=-2)                                 # (..., N, 2)
    nearest = np.argmin(distance, axis=-1)[..., None, None]
    toward_fence = -np.take_along_axis(direction, nearest, axis=-2)[..., 0, :]   # from outside: to the boundary
    away = np.where((norm(away) > 0.0)[..., None], away, -toward_fence)
    escape = np.where(is_inside[..., None], away, toward_fence)
    psi_escape = np.arctan2(escape[..., 1], escape[..., 0])

    psi = np.where(ok & is_inside, psi_sp, np.where(found & is_inside, nearest_end, psi_escape))
    return wrap_2pi(psi)
