"""Did a flight keep the rules? Over its record (positions (T, N, 2) m as the guidance flew on them): every
pair at least d_safety apart (Sec. 6, the d_min of Eq. 17), every vehicle outside every obstacle, and inside
the keep-in fence if the scenario has one. Each rule broken is named with its worst figure, who and when, so
that a flight that broke a rule says so (``gcs.live.mission``: exit 3 and the last line)."""
from typing import NamedTuple

import numpy as np

from ..guidance import geofence
from ..study.simulate import Flight

CHUNK_ELEMENTS = 4_000_000             # pairwise distances held at once


class Verdict(NamedTuple):
    broken: tuple          # one text per rule broken, the worst case of each
    figures: str           # the worst figure of every rule, broken or not


def _worst(values):
    """(value, t index, vehicle index) of the smallest finite value of (T, N) values; None if none."""
    v = np.where(np.isfinite(values), values, np.inf)
    if not np.isfinite(v).any():
        return None
    k, i = np.unravel_index(np.argmin(v), v.shape)
    return float(v[k, i]), int(k), int(i)


def _nearest(pos):
    """Each vehicle's distance to its nearest other (T, N) and who that is (T, N), in bounded chunks."""
    n = pos.shape[1]
    step = max(1, CHUNK_ELEMENTS // max(1, n * n))
    d, j = np.full(pos.shape[:2], np.inf), np.zeros(pos.shape[:2], dtype=int)
    for a in range(0, len(pos), step):
        gap = np.linalg.norm(pos[a:a + step, :, None, :] - pos[a:a + step, None, :, :], axis=-1)
        gap[:, np.arange(n), np.arange(n)] = np.inf
        gap[np.isnan(gap)] = np.inf                           # a vehicle never heard
        d[a:a + step], j[a:a + step] = gap.min(axis=2), gap.argmin(axis=2)
    return d, j


def judge(flight: Flight, s, sysids, known=None) -> Verdict:
    """The rules over the flight's record; ``sysids`` name its columns. NaN positions (a vehicle never
    heard) are left out, and so are those known (T, N) says were not known (a stale vehicle's last sample: the
    guidance avoided where it may have flown since, not that point)."""
    p, pos, t = s.parameters, flight.position_m, flight.t_s
    if known is not None:
        pos = np.where(np.asarray(known, dtype=bool)[..., None], pos, np.nan)
    broken, figures = [], []
    gap, other = _nearest(pos)
    nearest = _worst(gap)
    if nearest is not None:
        d, k, i = nearest
        j = int(other[k, i])
        figures.append(f"d_min {d:.1f} m")
        if d < p.d_safety_m:
            broken.append(f"separation {d:.1f} m < d_safety {p.d_safety_m:g} m "
                          f"(vehicles {sysids[min(i, j)]} and {sysids[max(i, j)]} at t = {t[k]:.1f} s)")
    obstacles = s.obstacle_arrays
    if len(obstacles.radius_m):
        clear = np.linalg.norm(pos[:, :, None, :] - obstacles.center_m, axis=-1) - obstacles.radius_m
        closest = _worst(clear.min(axis=2))
        if closest is not None:
            c, k, i = closest
            m = int(np.argmin(clear[k, i]))
            figures.append(f"obstacle clearance {c:.1f} m")
            if c < 0:
                broken.append(f"vehicle {sysids[i]} {-c:.1f} m inside obstacle {m + 1} at t = {t[k]:.1f} s")
    if s.fence is not None:
        inside = _worst(geofence.signed_distance_m(pos, s.fence.polygon_m))
        if inside is not None:
            f, k, i = inside
            figures.append(f"fence clearance {f:.1f} m")
            if f < 0:
                broken.append(f"vehicle {sysids[i]} {-f:.1f} m outside the fence at t = {t[k]:.1f} s")
    return Verdict(tuple(broken), ", ".join(figures))
