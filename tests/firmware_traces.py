"""Real firmware answers to scripted setpoints (tests/data/ardupilot-sitl/) and vehicle_sim's answers to the
same commands, through its physics (``vehicle_sim.physics.Swarm`` with the flavour's inner loop), and the
figures both are judged by: turn, reversal and stop times, speeds.

Commands as recorded (the traces' README): the copter gets velocity setpoints (north, east m/s), the plane
GUIDED_CHANGE_HEADING (compass deg, lateral acceleration limit 5 m/s²) and GUIDED_CHANGE_SPEED (airspeed).
"""
import csv
import math
from pathlib import Path

import numpy as np

from vehicle_sim.flavours import FLAVOURS
from vehicle_sim.params import Params
from vehicle_sim.physics import Airframe, Swarm

DATA = Path(__file__).resolve().parent / "data" / "ardupilot-sitl"
COPTER_TRACE, PLANE_TRACE = "arducopter_velocity_steps.csv", "arduplane_heading_speed_steps.csv"
COPTER_PHASES = {"east10": (0, 10), "north10": (10, 0), "south10": (-10, 0), "east5": (0, 5), "east14": (0, 14),
                 "stop": (0, 0)}                                       # (vn, ve) m/s
PLANE_PHASES = {"head0": (0, 15), "head90": (90, 15), "head270": (270, 15), "speed20": (270, 20),
                "speed12": (270, 12)}                                 # (course deg, airspeed m/s)
PLANE_TURN_ACCEL_M_S2 = 5.0                                           # param3 of the recorded GUIDED_CHANGE_HEADING
DT_S, RECORD_S = 0.05, 0.1
UNUSED_AIRFRAME = Airframe(0.0, 1.0, 1.0, 2.5, 1.5, 1.0, 1.0, False)  # climb limits only: the loop flies


def load(name):
    """A trace as arrays: t_s, phase, vn, ve, speed, course_deg (compass), airspeed (NaN where not sent)."""
    with open(DATA / name, newline="") as f:
        rows = list(csv.DictReader(f))
    col = lambda key: np.array([float(r[key]) if r[key] else np.nan for r in rows])   # noqa: E731
    return {"t_s": col("t_s"), "phase": np.array([r["phase"] for r in rows]), "vn": col("vn_m_s"),
            "ve": col("ve_m_s"), "speed": col("ground_speed_m_s"), "course_deg": col("course_deg"),
            "airspeed": col("airspeed_m_s")}


def phase_times(trace, phases):
    """[(phase, start_s, end_s)] of the given phases, in the trace's order."""
    t, ph = trace["t_s"], trace["phase"]
    out = []
    for name in phases:
        idx = np.flatnonzero(ph == name)
        end = t[idx[-1] + 1] if idx[-1] + 1 < len(t) else t[idx[-1]]
        out.append((name, t[idx[0]], end))
    return out


def swarm_for(flavour, overrides=None, heading_rad=0.0):
    cls = FLAVOURS[flavour]
    loop = cls.loop_class(1, **cls.loop_settings(Params(cls.make_param_specs(), overrides=overrides)))
    return Swarm(UNUSED_AIRFRAME, [[0.0, 0.0]], [heading_rad], loop=loop)


def plane_envelope():
    """The Envelope a bridge reads from vehicle_sim's arduplane at its firmware defaults."""
    from gcs.mavlink.autopilots import ArduPlane
    d = Params(FLAVOURS["arduplane"].make_param_specs())
    return ArduPlane.envelope(d["AIRSPEED_MIN"], d["AIRSPEED_MAX"], d["ROLL_LIMIT_DEG"], d["TECS_SINK_MIN"],
                              d["RLL2SRV_TCONST"])


def _record(s, t_s, out):
    v = s.ground_velocity_m_s()[0]
    out.append((t_s, v[1], v[0], float(np.hypot(*v)), (90.0 - math.degrees(s.heading_rad[0])) % 360.0,
                float(s.speed_m_s[0]) / s.loop.eas2tas))                 # the airspeed it reports (VFR_HUD)


def _fly(s, t_s, until_s, out):
    while t_s < until_s - 1e-9:
        s.step(DT_S)
        t_s += DT_S
        if round(t_s / DT_S) % round(RECORD_S / DT_S) == 0:
            _record(s, t_s, out)
    return t_s


def _as_trace(out, phases, times):
    a = np.array(out)
    phase = np.full(len(a), "", dtype=object)
    for name, start, end in times:
        phase[(a[:, 0] >= start) & (a[:, 0] < end)] = name
    return {"t_s": a[:, 0], "phase": phase.astype(str), "vn": a[:, 1], "ve": a[:, 2], "speed": a[:, 3],
            "course_deg": a[:, 4], "airspeed": a[:, 5]}


def replay_copter(flavour="arducopter", overrides=None, trace=None):
    """The copter trace's velocity steps, each for its recorded duration, from a hover at 30 m."""
    times = phase_times(trace or load(COPTER_TRACE), COPTER_PHASES)
    s = swarm_for(flavour, overrides)
    s.take_off(0, 30.0)
    out, t = [], times[0][1] - 20.0
    t = _fly(s, t, times[0][1], [])
    for name, _, end in times:
        vn, ve = COPTER_PHASES[name]
        s.fly_velocity(0, math.atan2(vn, ve) if (vn or ve) else float(s.heading_rad[0]), math.hypot(vn, ve))
        t = _fly(s, t, end, out)
    return _as_trace(out, COPTER_PHASES, times)


def replay_plane(overrides=None, trace=None):
    """The plane trace's heading and speed steps, from the course and airspeed it had when they began."""
    trace = trace or load(PLANE_TRACE)
    times = phase_times(trace, PLANE_PHASES)
    t0 = times[0][1]
    before = (trace["t_s"] <= t0) & (trace["t_s"] > t0 - 1.0)
    s = swarm_for("arduplane", overrides, math.radians(90.0 - trace["course_deg"][before][-1]))
    s.take_off(0, 50.0, float(np.nanmean(trace["airspeed"][before])))
    s.alt_m[0] = 50.0
    out, t = [], t0
    for name, _, end in times:
        course_deg, airspeed = PLANE_PHASES[name]
        s.fly_velocity(0, math.radians(90.0 - course_deg), airspeed, PLANE_TURN_ACCEL_M_S2)
        t = _fly(s, t, end, out)
    return _as_trace(out, PLANE_PHASES, times)


def _since(trace, phase):
    m = trace["phase"] == phase
    return trace["t_s"][m] - trace["t_s"][m][0], m


def _first(t, mask):
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if len(idx) else math.inf


def _within_deg(course_deg, target_deg, tol_deg=10.0):
    return np.abs((course_deg - target_deg + 180.0) % 360.0 - 180.0) < tol_deg


def copter_figures(trace):
    """turn_s: 90° turn at 10 m/s until the course is within 10° of north; dip_m_s: its lowest speed;
    reversal_s: north → south until within 10° of south; cap_m_s: speed flown when 14 m/s is asked (its last
    2 s); stop_s: from full speed to below 1 m/s; speed10_m_s, speed5_m_s: speeds at the end of east10, east5."""
    f = {}
    t, m = _since(trace, "north10")
    f["turn_s"] = _first(t, _within_deg(trace["course_deg"][m], 0.0) & (trace["speed"][m] > 5.0))
    f["dip_m_s"] = float(trace["speed"][m].min())
    t, m = _since(trace, "south10")
    f["reversal_s"] = _first(t, _within_deg(trace["course_deg"][m], 180.0) & (trace["speed"][m] > 1.0))
    t, m = _since(trace, "east14")
    f["cap_m_s"] = float(trace["speed"][m][t > t[-1] - 2.0].mean())
    t, m = _since(trace, "stop")
    f["stop_s"] = _first(t, trace["speed"][m] < 1.0)
    for phase, key in (("east10", "speed10_m_s"), ("east5", "speed5_m_s")):
        t, m = _since(trace, phase)
        f[key] = float(trace["speed"][m][t > t[-1] - 1.0].mean())
    return f


def plane_figures(trace):
    """head0_s, head90_s, head270_s: until the course is within 10° of the new heading; speed20_s: airspeed
    15 → 19.5 m/s; cruise15_m_s: airspeed at the end of head90; speed12_end_m_s: airspeed 15 s after 12 m/s
    was asked (from 20); airspeed_min_m_s: the lowest airspeed flown."""
    f = {}
    for phase, heading in (("head0", 0.0), ("head90", 90.0), ("head270", 270.0)):
        t, m = _since(trace, phase)
        f[phase + "_s"] = _first(t, _within_deg(trace["course_deg"][m], heading))
    t, m = _since(trace, "speed20")
    f["speed20_s"] = _first(t, trace["airspeed"][m] > 19.5)
    t, m = _since(trace, "head90")
    f["cruise15_m_s"] = float(np.nanmean(trace["airspeed"][m][t > t[-1] - 2.0]))
    t, m = _since(trace, "speed12")
    f["speed12_end_m_s"] = float(np.nanmean(trace["airspeed"][m][t > t[-1] - 1.0]))
    air = trace["airspeed"][np.isin(trace["phase"], list(PLANE_PHASES))]
    f["airspeed_min_m_s"] = float(np.nanmin(air))
    return f
