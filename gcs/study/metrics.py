"""Performance indices of Sec. 6 (Eq. 16–19), packing density, and the measures of the paper's claims."""
import math

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, cKDTree

from ..guidance import geofence, neighbourhood

_CHUNK_ELEMENTS = 4_000_000  # pairwise distances held at once


def _pair_distances(position_m, first, second):
    """Yield (slice, distances (t, P)) of the pairs (first[k], second[k]) over the time axis in bounded chunks."""
    t = position_m.shape[0]
    step = max(1, _CHUNK_ELEMENTS // max(1, 2 * len(first)))
    for a in range(0, t, step):
        p = position_m[a:a + step]
        yield slice(a, a + step), np.linalg.norm(p[:, second] - p[:, first], axis=-1)


def pair_extremes(position_m):
    """d_min(t), d_max(t) over all pairs (Eq. 17–19). position_m (T, N, 2) → two (T,); NaN if N < 2.

    Large swarms: d_min from a k-d tree's nearest neighbour, d_max among the convex hull's vertices
    (the farthest pair always lies on the hull), one step at a time."""
    t, n = position_m.shape[:2]
    d_min, d_max = np.full(t, np.nan), np.full(t, np.nan)
    if n < 2:
        return d_min, d_max
    if n > neighbourhood.ALL_PAIRS_MAX:
        for k, p in enumerate(position_m):
            d_min[k] = cKDTree(p).query(p, k=2)[0][:, 1].min()
            hull = p[ConvexHull(p).vertices]
            d_max[k] = np.linalg.norm(hull[None] - hull[:, None], axis=-1).max()
        return d_min, d_max
    for sl, pairs in _pair_distances(position_m, *np.triu_indices(n, 1)):
        d_min[sl], d_max[sl] = pairs.min(axis=1), pairs.max(axis=1)
    return d_min, d_max


def d_mean(position_m, neighbors):
    """d_mean(t) of Eq. 16: mean length of the arcs (i, j ∈ N_i(t)). neighbors (T, N, 2), −1 empty → (T,)."""
    valid = neighbors >= 0
    j = np.maximum(neighbors, 0)
    other = position_m[np.arange(position_m.shape[0])[:, None, None], j]     # (T, N, 2, 2)
    length = np.linalg.norm(other - position_m[:, :, None, :], axis=-1)
    arcs = valid.sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(arcs > 0, np.where(valid, length, 0.0).sum(axis=(1, 2)) / arcs, np.nan)


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def _chain(points):
    """One monotone chain (Andrew) of each time step's points, already sorted: (T, N, 2) →
    vertices (T, N, 2) and their count (T,). Vectorised over T; the loop runs over the N points."""
    t, n = points.shape[:2]
    rows = np.arange(t)
    chain = np.zeros_like(points)
    size = np.zeros(t, dtype=int)
    for k in range(n):
        p = points[:, k]
        check = rows[size >= 2]
        while check.size:   # pop while the last two vertices and p do not turn counter-clockwise
            s = size[check]
            check = check[_cross(chain[check, s - 2], chain[check, s - 1], p[check]) <= 0.0]
            size[check] -= 1
            check = check[size[check] >= 2]     # a row that did not pop would not pop again: not checked
        chain[rows, size] = p
        size += 1
    return chain, size


def hull_area_perimeter(position_m):
    """Area and perimeter of the convex hull of each step's positions, (T, N, 2) → two (T,).
    Collinear points or N < 3 give a segment: area 0, perimeter twice its length."""
    order = np.lexsort((position_m[..., 1], position_m[..., 0]), axis=-1)
    ordered = np.take_along_axis(position_m, order[..., None], axis=1)
    area, perimeter = np.zeros(len(position_m)), np.zeros(len(position_m))
    for points in (ordered, ordered[:, ::-1]):            # lower chain, then upper chain
        chain, size = _chain(points)
        a, b = chain[:, :-1], chain[:, 1:]
        edge = np.arange(chain.shape[1] - 1) < (size - 1)[:, None]
        perimeter += np.where(edge, np.hypot(*(b - a).transpose(2, 0, 1)), 0.0).sum(axis=1)
        area += 0.5 * np.where(edge, a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], 0.0).sum(axis=1)
    return area, perimeter


def packing_density(position_m, d_desired_m: float):
    """density(t) = N·π(d̄/2)² / area(convex hull of the circles of radius d̄/2)   (paper-notes' reading)
    = N·π r² / (A_hull + P_hull·r + π r²), r = d̄/2. position_m (T, N, 2) → (T,)."""
    r = 0.5 * d_desired_m
    area, perimeter = hull_area_perimeter(position_m)
    return position_m.shape[1] * math.pi * r * r / (area + perimeter * r + math.pi * r * r)


def obstacle_clearance(position_m, center_m, radius_m):
    """Smallest distance from any vehicle to any obstacle surface, per step (T,); +inf without obstacles."""
    if len(radius_m) == 0:
        return np.full(position_m.shape[0], np.inf)
    d = np.linalg.norm(position_m[:, :, None, :] - center_m, axis=-1) - radius_m
    return d.min(axis=(1, 2))


def subswarms(position_m, link_m: float) -> int:
    """Connected components of the graph of pairs closer than link_m (2d̄ in the claims). (N, 2) → int."""
    d = np.linalg.norm(position_m[None, :, :] - position_m[:, None, :], axis=-1)
    return int(connected_components(d < link_m, directed=False)[0])


def filter_summary(report) -> dict | None:
    """How often and how much the safety filter changed the paper's command, from its per-step ``Report``
    (T, N) arrays: vehicle-steps changed (count and fraction), the heading change (deg) and |speed change|
    (m/s) over those, mean and max, and the vehicle-steps boxed in (even the backup short of a constraint)."""
    if report is None:
        return None
    changed = np.asarray(report.changed, dtype=bool)
    heading = np.degrees(np.asarray(report.heading_change_rad)[changed])
    speed = np.abs(np.asarray(report.speed_change_m_s)[changed])

    def stat(values, how):
        return round(float(how(values)), 6) if values.size else 0.0

    return {"changed_vehicle_steps": int(changed.sum()), "changed_fraction": stat(changed, np.mean),
            "heading_change_deg_mean": stat(heading, np.mean), "heading_change_deg_max": stat(heading, np.max),
            "speed_change_m_s_mean": stat(speed, np.mean), "speed_change_m_s_max": stat(speed, np.max),
            "boxed_in_vehicle_steps": int(np.sum(report.boxed_in))}


def summary(flight, s, scheme, seed: int) -> dict:
    """metrics.json of a flight: the paper's indices over the whole flight and the claim measures; with a
    keep-in fence, also its clearance (m, the smallest signed distance inside the polygon, negative outside);
    with the safety filter, what it changed (``filter_summary``; null when off)."""
    p = s.parameters
    fence = s.fence
    pos = flight.position_m
    d_min_t, d_max_t = pair_extremes(pos)
    density = packing_density(pos, p.d_desired_m)
    obstacles = s.obstacle_arrays
    clear = obstacle_clearance(pos, obstacles.center_m, obstacles.radius_m)
    dm = d_mean(pos, flight.neighbors)
    near = clear < p.d_desired_m            # some vehicle within d̄ of an obstacle surface

    def mean_where(mask):
        values = dm[mask & np.isfinite(dm)]
        return float(values.mean()) if values.size else None

    def num(x):
        return None if x is None or not np.isfinite(x) else round(float(x), 6)

    return {
        "scenario": s.name, "scheme": getattr(scheme, "value", scheme), "vehicles": int(pos.shape[1]),
        "seed": int(seed),
        "d_min": num(np.nanmin(d_min_t)) if np.isfinite(d_min_t).any() else None,
        "d_max": num(np.nanmax(d_max_t)) if np.isfinite(d_max_t).any() else None,
        "d_mean": num(np.nanmean(dm)) if np.isfinite(dm).any() else None,
        "d_mean_near_obstacles": num(mean_where(near)), "d_mean_clear_of_obstacles": num(mean_where(~near)),
        "d_desired_m": p.d_desired_m, "d_safety_m": p.d_safety_m,
        "packing_density": {"min": num(density.min()), "mean": num(density.mean()), "max": num(density.max())},
        "min_obstacle_clearance_m": num(clear.min()),
        **({} if fence is None else
           {"min_fence_clearance_m": num(geofence.signed_distance_m(pos, fence.polygon_m).min())}),
        "arrived": bool(flight.arrived), "t_arrival_s": num(flight.t_arrival_s),
        "duration_s": num(flight.t_s[-1]),
        "mean_abs_turn_rate_deg_s": num(np.degrees(np.abs(flight.turn_rate_rad_s).mean())),
        "subswarms_final": subswarms(pos[-1], 2.0 * p.d_desired_m),
        "safety_filter": filter_summary(getattr(flight, "filtered", None)),
    }
