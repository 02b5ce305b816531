"""The bridge's guidance offline against vehicle_sim's firmware-like copters: docs/bridge.md's numbers on the
stop backup's freezes and on the response lag's margin, without sockets or processes.

    PYTHONPATH=. python benchmarks/slew_swarm.py [--seeds 6] [--nose] [--no-predict] [--lag-margin-scale S]
                                                 [--predict-slew] [--loiter] [--tell-setpoint] [--only TEXT]

Five copters per flight, scenarios 1-4 × the three schemes × seeds; each flies the swarm as the live bridge does
(the scenario within ArduCopter's envelope, τ 1.5 s, the stop backup, each setpoint checked held two periods,
planned from where it acts: ``formation.hover_course``, then ``model.Delay.ahead``; told the plan's velocity a
step on, ``formation.Tick``), and each vehicle answers as vehicle_sim's ArduCopter does (``VelocitySlew``:
2.5 m/s², 5 m/s³, a 1 s velocity loop; its heading in a hover its nose, which stays put). --nose plans a still copter from its nose, --no-predict from the state now (the
bridge's --no-predict), --lag-margin-scale with S times ``safety.lag_margin_m`` in the margin, --predict-slew through
the copters' own slew (a copy of each one's inner state, the last setpoint held for τ: the best a slew model in
the bridge could predict), --loiter with the loiter backup at the scenario's V_min instead of the stop (the
bridge's before it took hovering from the flavour), --tell-setpoint told the setpoint itself (the bridge's
before it told a multirotor the plan; with --no-predict nothing else is told), --only the flights whose
"config:scheme:seed" contains TEXT. One row per flight, then the counts: separation below d_safety, obstacles
entered, arrivals, the longest hold still.
"""
import argparse
import copy
import sys
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from gcs import guidance, scenario
from gcs.guidance import model, safety
from gcs.guidance.control import Scheme
from gcs.mavlink.autopilots.arducopter import ArduCopter
from gcs.study import formation
from vehicle_sim.inner_loops import VelocitySlew

CONFIGS = [f"configs/scenario{k}.yaml" for k in (1, 2, 3, 4)]
N = 5


def flight(config, scheme: Scheme, seed: int, nose=False, predict=True, lag_margin_scale=1.0,
           predict_slew=False, loiter=False, tell_setpoint=False) -> dict:
    """One flight until arrival or the time limit → its d_min, obstacle clearance, arrival time, longest hold."""
    s = scenario.load(config)
    envelope = s.parameters.envelope.tighter(ArduCopter.envelope(1000, 250, 3000, 5, 1))
    p = replace(s.parameters.within(envelope), speed_min_m_s=s.parameters.speed_min_m_s, hovers=not loiter,
                safety_hold_steps=safety.LIVE_HOLD_STEPS, safety_filter=True)
    if lag_margin_scale != 1.0:
        p = replace(p, safety_margin_m=p.safety_rules.margin_m
                    + (lag_margin_scale - 1.0) * safety.lag_margin_m(p.envelope))
    dt, start = p.dt_s, scenario.start_state(s, N, seed)
    state = model.State(start.position_m, start.heading_rad, np.zeros(N))
    topology = (guidance.fixed_topology(state.position_m[None], p.topology_two_neighbours)[0]
                if scheme is Scheme.FIXED_LEADER else None)
    obstacles = guidance.Obstacles(np.array([o.center_m for o in s.obstacles]).reshape(-1, 2),
                                   np.array([o.radius_m for o in s.obstacles]))
    slew, delay = VelocitySlew(N, 10.0, 2.5, 5.0, 1.0), model.Delay(state, p.response_lag_s)
    still, held, d_min, clear = np.zeros(N), 0.0, np.inf, np.inf
    for k in range(int(s.arrival.time_limit_s / dt)):
        t = k * dt
        target = s.target.position_at(np.array([t]))[0]
        if np.linalg.norm(state.position_m.mean(axis=0) - target) <= s.arrival.radius_m:
            return dict(d_min=d_min, clearance=clear, arrival=t, held=held)
        seen = state if nose else formation.hover_course(state, p.envelope, delay.given()[0])
        if predict_slew:
            seen = slewed(copy.deepcopy(slew), seen, delay.given(), p.response_lag_s, dt)
        elif predict:
            seen = delay.ahead(seen, t, p.envelope, p.k_psi_1_s, p.k_v_1_s, dt)
        sp = guidance.step(seen, target, obstacles, p, scheme, topology, fence=s.fence)
        delay.give(t, sp.heading_rad, sp.speed_m_s)
        still = np.where(sp.filtered.held_still, still + dt, 0.0)
        held = max(held, float(still.max()))
        told = (sp.heading_rad, sp.speed_m_s)
        if predict and not tell_setpoint:            # as the bridge tells a multirotor: formation.Tick
            planned = model.track(seen, *told, dt, p.envelope, p.k_psi_1_s, p.k_v_1_s)
            told = (planned.heading_rad, planned.speed_m_s)
        state = slewed(slew, state, told, dt, dt)
        apart = np.linalg.norm(state.position_m[:, None] - state.position_m, axis=-1) + np.diag(np.full(N, np.inf))
        d_min = min(d_min, float(apart.min()))
        clear = min(clear, float((np.linalg.norm(state.position_m[:, None] - obstacles.center_m, axis=-1)
                                  - obstacles.radius_m).min()))
    return dict(d_min=d_min, clearance=clear, arrival=None, held=held)


def slewed(slew: VelocitySlew, state: model.State, setpoint, duration_s: float, dt: float) -> model.State:
    """state flown by the copters' slew for duration_s on one setpoint (ψ, V)."""
    for _ in range(int(round(duration_s / dt))):
        plant = SimpleNamespace(heading_rad=state.heading_rad, speed_m_s=state.speed_m_s, n=N,
                                airborne=np.ones(N, dtype=bool))
        u_psi, u_v, limits = slew.commands(plant, *setpoint, dt)
        state = model.step(state, u_psi, u_v, dt, limits)
    return state


def main():
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--seeds", type=int, default=6)
    a.add_argument("--nose", action="store_true")
    a.add_argument("--no-predict", action="store_true")
    a.add_argument("--lag-margin-scale", type=float, default=1.0)
    a.add_argument("--predict-slew", action="store_true")
    a.add_argument("--loiter", action="store_true")
    a.add_argument("--tell-setpoint", action="store_true")
    a.add_argument("--only", default="")
    o = a.parse_args()
    rows = []
    print("| scenario | scheme | seed | d_min (m) | clearance (m) | arrival (s) | longest hold (s) |")
    print("|---|---|---|---|---|---|---|")
    for config in CONFIGS:
        d_safety = scenario.load(config).parameters.d_safety_m
        for scheme in Scheme:
            for seed in range(o.seeds):
                if o.only not in f"{config}:{scheme.value}:{seed}":
                    continue
                r = flight(config, scheme, seed, o.nose, not o.no_predict, o.lag_margin_scale, o.predict_slew,
                           o.loiter, o.tell_setpoint)
                rows.append((r, d_safety))
                arrival = "–" if r["arrival"] is None else f"{r['arrival']:.1f}"
                print(f"| {config} | {scheme.value} | {seed} | {r['d_min']:.2f} | {r['clearance']:.2f} | {arrival} | "
                      f"{r['held']:.1f} |", flush=True)
    print(f"\n{len(rows)} flights: {sum(r['d_min'] < d for r, d in rows)} below d_safety, "
          f"{sum(r['clearance'] < 0 for r, _ in rows)} entered an obstacle, "
          f"{sum(r['arrival'] is not None for r, _ in rows)} arrived, "
          f"the longest hold {max(r['held'] for r, _ in rows):.1f} s",
          file=sys.stderr)


if __name__ == "__main__":
    main()
