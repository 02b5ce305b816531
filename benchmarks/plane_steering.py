"""Five firmware-like ArduPlanes (vehicle_sim's physics, no sockets) on configs/fixed-wing.yaml, guided by the
bridge's guidance (live rules, the plane's envelope, planning through its response lag) at 10 Hz, each tick's
heading asked as the bridge asks it (``ArduPlane.turn_command``: Eq. 14's turn) or, with --course, as the
guidance's course itself (GUIDED's own heading loop); the airspeed slewed at a_lon as GUIDED_CHANGE_SPEED's
param3 asks. Prints d_min and the obstacle clearance per flight, from the physics' truth.

    PYTHONPATH=. python benchmarks/plane_steering.py [--course] [--seeds 0 1 2]
"""
import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from firmware_traces import UNUSED_AIRFRAME, plane_envelope  # noqa: E402
from gcs import guidance, scenario  # noqa: E402
from gcs.guidance import model, tracking  # noqa: E402
from gcs.guidance.control import Scheme  # noqa: E402
from gcs.mavlink.autopilots import ArduPlane  # noqa: E402
from gcs.mavlink.clock import Clock  # noqa: E402
from gcs.mavlink.telemetry import VehicleState  # noqa: E402
from gcs.study import formation  # noqa: E402
from vehicle_sim.flavours import FLAVOURS  # noqa: E402
from vehicle_sim.params import Params as SimParams  # noqa: E402
from vehicle_sim.physics import Swarm  # noqa: E402

N, SUBSTEPS = 5, 5


def fly(scheme: Scheme, seed: int, course: bool):
    s = formation.live(scenario.load(ROOT / "configs" / "fixed-wing.yaml"))
    cls = FLAVOURS["arduplane"]
    defaults = SimParams(cls.make_param_specs())
    envelope = s.parameters.envelope.tighter(plane_envelope())
    p = s.parameters.within(envelope)
    start = scenario.start_state(s, N, seed)
    sim = Swarm(UNUSED_AIRFRAME, start.position_m, start.heading_rad, loop=cls.loop_class(N, **cls.loop_settings(defaults)))
    states = [VehicleState(i + 1, params={"GUIDED_P": defaults["GUIDED_P"]}) for i in range(N)]
    planes = [ArduPlane(i + 1, states[i], None, None, Clock(1.0), p) for i in range(N)]
    for i in range(N):
        sim.take_off(i, s.altitude_m, float(start.speed_m_s[i]))
    topology = guidance.fixed_topology(start.position_m, p.topology_two_neighbours) if scheme is Scheme.FIXED_LEADER else None
    obstacles, target = s.obstacle_arrays, np.asarray(s.target.position_at(0.0))
    delay = model.Delay(start, envelope.response_lag_s)
    asked = start.speed_m_s.copy()
    d_min, clearance, t = np.inf, np.inf, 0.0
    while t < s.arrival.time_limit_s:
        now = model.State(sim.position_m.copy(), sim.heading_rad.copy(), sim.speed_m_s.copy())
        gaps = np.linalg.norm(now.position_m[:, None] - now.position_m[None], axis=-1)[~np.eye(N, dtype=bool)]
        d_min = min(d_min, gaps.min())
        clearance = min(clearance, (np.linalg.norm(now.position_m[:, None] - obstacles.center_m, axis=-1)
                                    - obstacles.radius_m).min())
        if np.linalg.norm(now.position_m.mean(axis=0) - target) <= s.arrival.radius_m:
            return t, d_min, clearance
        ahead = delay.ahead(now, t, envelope, p.k_psi_1_s, p.k_v_1_s, p.dt_s)
        sp = guidance.step(ahead, target, obstacles, p, scheme, topology)
        u, _ = tracking.commands(ahead.heading_rad, ahead.speed_m_s, sp.heading_rad, sp.speed_m_s, k_psi=p.k_psi_1_s,
                                 k_v=p.k_v_1_s, turn_rate_max_rad_s=p.turn_rate_max_rad_s)
        delay.give(t, sp.heading_rad, sp.speed_m_s)
        step = envelope.longitudinal_accel_max_m_s2 * p.dt_s
        asked += np.clip(sp.speed_m_s - asked, -step, step)
        for i, plane in enumerate(planes):
            states[i].heading_rad, states[i].speed_m_s = float(now.heading_rad[i]), float(now.speed_m_s[i])
            heading, accel = (plane.course_command(float(sp.heading_rad[i]), float(sp.speed_m_s[i])) if course else
                              plane.turn_command(float(sp.heading_rad[i]), float(sp.speed_m_s[i]), float(u[i])))
            sim.fly_velocity(i, heading, float(asked[i]), accel)
        for _ in range(SUBSTEPS):
            sim.step(p.dt_s / SUBSTEPS)
        t += p.dt_s
    return None, d_min, clearance


def main():
    a = argparse.ArgumentParser(description=__doc__)
    a.add_argument("--course", action="store_true", help="send the guidance's course, not Eq. 14's turn")
    a.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = a.parse_args()
    print("| scheme | seed | arrival (s) | d_min (m) | obstacle clearance (m) |\n|---|---|---|---|---|")
    for scheme in (Scheme.FREE_LEADER, Scheme.FIXED_LEADER):
        for seed in args.seeds:
            t, d_min, clearance = fly(scheme, seed, args.course)
            print(f"| {scheme.value} | {seed} | {'-' if t is None else f'{t:.1f}'} | {d_min:.1f} | {clearance:.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
