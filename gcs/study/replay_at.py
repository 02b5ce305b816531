"""``gcs-swarm replay LOG --at T``: one tick of a replayed flight, explained: for every vehicle what the guidance
saw (where, how old, how far the prediction flew it on), its role and neighbours, what threatened it (the
nearest vehicles, obstacles and the fence, each with its bearing off the vehicle's nose), the setpoint sent and
recomputed, and the safety filter's verdict (each field of its ``safety.Report``)."""
import math

import numpy as np

from ..guidance import geofence
from .replay import Replay

NEAREST = 2                       # vehicles and obstacles listed as threats per vehicle


def _bearing(heading_rad: float, offset_m) -> str:
    """Where offset_m (2,) lies off the nose ψ: "35° left", "120° right", "ahead"."""
    off = math.degrees(math.remainder(math.atan2(offset_m[1], offset_m[0]) - heading_rad, 2 * math.pi))
    return "ahead" if abs(off) < 0.5 else f"{abs(off):.0f}° {'left' if off > 0 else 'right'}"


def _turn(from_rad: float, to_rad: float) -> str:
    d = math.degrees(math.remainder(to_rad - from_rad, 2 * math.pi))
    return "straight on" if abs(d) < 0.05 else f"{abs(d):.1f}° {'left' if d > 0 else 'right'}"


def _value(name: str, x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    return f"{math.degrees(x):.2f}°" if name.endswith("_rad") else f"{float(x):.3f}"


def explain(r: Replay, t_s: float) -> str:
    """The tick nearest formation time t_s, one block of lines per vehicle."""
    k = int(np.argmin([abs(m.t - t_s) for m in r.moments]))
    m, s = r.moments[k], r.scenario
    seen, tick, ids = m.seen, m.tick, m.columns
    how = "re-run from its tick record" if r.recorded else "best effort, from the telemetry"
    lines = [f"tick {k} at t = {m.t:.2f} s (vehicle clock {m.now:.3f} s; asked {t_s:g} s), {how}; {r.scheme.value}, "
             f"target ({m.target_m[0]:.1f}, {m.target_m[1]:.1f}) m"]
    o = s.obstacle_arrays
    gap = np.linalg.norm(seen.position_m[:, None] - seen.position_m[None], axis=-1)
    for i, vid in enumerate(ids):
        p, psi = seen.position_m[i], float(seen.heading_rad[i])
        role = ("leader" if tick.leader[i] else "follower") if tick.fresh[i] else "stale (no setpoint, avoided)"
        lines.append(f"vehicle {vid}: {role}, seen at ({p[0]:.1f}, {p[1]:.1f}) m, ψ {math.degrees(psi):.1f}° "
                     f"V {seen.speed_m_s[i]:.2f} m/s; its position {m.age_s[i]:.3f} s old, "
                     f"flown on {m.lead_s[i]:.3f} s")
        if tick.fresh[i]:
            out = float(tick.heading_rad[i])
            said = (f"  setpoint ψ {math.degrees(out % (2 * math.pi)):.2f}° V {tick.speed_m_s[i]:.2f} m/s "
                    f"({_turn(psi, out)})")
            if vid in m.sent:
                rec = m.sent[vid]
                said += (f"; sent ψ {math.degrees(rec[0]):.2f}° V {rec[1]:.2f} m/s, "
                         + ("reproduced" if m.reproduced[vid] else "DIFFERS"))
            lines.append(said)
            nb = [f"{ids[j]} at {gap[i, j]:.1f} m ({_bearing(psi, seen.position_m[j] - p)})"
                  for j in tick.neighbors[i] if j >= 0]
            lines.append("  neighbours: " + (", ".join(nb) if nb else "none"))
        others = [j for j in np.argsort(gap[i]) if j != i and np.isfinite(gap[i, j])][:NEAREST]
        threats = [f"vehicle {ids[j]}{'' if tick.fresh[j] else ' (stale)'} at {gap[i, j]:.1f} m "
                   f"({_bearing(psi, seen.position_m[j] - p)})" for j in others]
        surface = np.linalg.norm(o.center_m - p, axis=-1) - o.radius_m
        threats += [f"obstacles[{j}] surface at {surface[j]:.1f} m ({_bearing(psi, o.center_m[j] - p)})"
                    for j in np.argsort(surface)[:NEAREST]]
        if s.fence is not None:
            threats.append(f"fence {float(geofence.signed_distance_m(p, s.fence.polygon_m)):.1f} m inside")
        lines.append("  nearest: " + "; ".join(threats))
        f = tick.filtered
        lines.append("  safety filter: " + ("off" if f is None else ", ".join(
            f"{name} {_value(name, getattr(f, name)[i])}" for name in f._fields)))
    return "\n".join(lines)
