"""``gcs-swarm watch``: a ground station that only listens to the swarm bus and commands nothing.

It shows the live view (one row per vehicle, as the agents publish them), and from the formation start the
first agent published it records, ``rate_hz`` times a vehicle second, every vehicle's newest state (position,
heading, speed, neighbours, role, turn rate as its own agent flew them) into the run directory the bridge
writes: trajectory.csv, metrics.json (``watch``: the agents' formation starts, ``formation_start_boot_s`` per
vehicle, the bus traffic), trajectories.png, replay.html. Its formation time is vehicle time, paced by the
vehicles' own clocks as the agents' is. It ends when an agent publishes the swarm's arrival (or on Ctrl-C; when
nothing is heard within ``wait_s`` wall seconds, the agents' processes starting; or when the swarm, once
heard, is silent for ``silence_s`` vehicle seconds); exit 3, as the bridge, when the record broke a rule
(``gcs.live.rules``: separation, an obstacle, the fence). It never sends anything but its own subscription, so
killing it changes nothing in flight.
"""
import json
import logging
import math
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import liveview, swarmbus
from .mission import EXIT_FAILED, EXIT_OK, EXIT_RULE_BROKEN, Record
from ..guidance.control import Scheme
from ..guidance.model import State
from ..mavlink.clock import Clock
from ..scenario import Scenario
from ..study import formation, runlog

log = logging.getLogger(__name__)


class _WallLoop:
    """The clock's time source outside an event loop."""

    time = staticmethod(time.monotonic)


@dataclass(frozen=True)
class Options:
    scenario: Scenario
    scheme: Scheme
    vehicles: int
    name: str = "swarm"
    endpoints: tuple = ()
    rate_hz: float = 10.0
    time_scale: float = 1.0
    stale_s: float = 1.5
    silence_s: float = 60.0           # vehicle s with nothing heard, once heard: the watch ends
    wait_s: float = 120.0             # wall s for the first state heard (the agents' processes start)
    log_dir: str | None = None
    figure: bool = True
    tty: bool | None = None


class Watch:
    def __init__(self, o: Options, stream=None):
        self.o, self.s = o, o.scenario
        self.ids = list(range(1, o.vehicles + 1))
        self.view = liveview.LiveView(stream, o.tty)
        self.record = Record()
        self.stop_reason = None
        self.t_arrival = None
        self.clock = Clock(o.time_scale, loop=_WallLoop())     # vehicle time, paced by the vehicles' clocks

    def _vehicle_s(self, wall_s: float) -> float:
        return wall_s * self.o.time_scale

    def _vehicle_of(self, wall_s: float) -> float:
        """The vehicle clock at Unix time wall_s (in the past)."""
        return self.clock.now() - self._vehicle_s(max(time.time() - wall_s, 0.0))

    def _snapshot(self, now_wall: float):
        """Every vehicle's newest state as arrays over ids: (states by id, State, ages in vehicle s)."""
        heard = list(self.bus.latest.items())
        self.clock.pace([(vid, st.boot_s, self._vehicle_of(at)) for vid, (st, at) in heard])
        latest = {vid: st for vid, (st, _) in heard}
        position = np.full((len(self.ids), 2), np.nan)
        heading, speed, age = np.zeros(len(self.ids)), np.zeros(len(self.ids)), np.full(len(self.ids), np.inf)
        for vid, st in latest.items():
            k = vid - 1
            position[k], heading[k], speed[k] = st.position_m, st.heading_rad, st.speed_m_s
            age[k] = self._vehicle_s(max(now_wall - st.fix_wall_s, 0.0))
        return latest, State(position, heading, speed), age

    def _record(self, latest, state, age, t) -> None:
        n = len(self.ids)
        leader, turn = np.zeros(n, dtype=bool), np.zeros(n)
        fresh = age <= self.o.stale_s                # a stale vehicle's last word on its role is out of date
        neighbours = self._neighbours(latest, fresh)
        for vid, st in latest.items():
            if fresh[vid - 1]:
                leader[vid - 1], turn[vid - 1] = st.leader, st.turn_rate_rad_s
        tick = formation.Tick(fresh, state.heading_rad, state.speed_m_s, neighbours, leader, turn)
        self.record.add(t, state, tick, np.asarray(self.s.target.position_at(t), dtype=float), fresh)

    def _rows(self, latest, age, target):
        rows = []
        for vid in self.ids:
            st = latest.get(vid)
            if st is None:
                rows.append(liveview.Row(vid, "?", "?", False, "unheard", "", "", math.nan, math.nan, math.inf))
                continue
            role = "" if st.start_wall_s is None else ("leader" if st.leader else "follower")
            role = "stale" if age[vid - 1] > self.o.stale_s else role
            dist = float(np.hypot(*(np.asarray(st.position_m) - target)))
            rows.append(liveview.Row(vid, "agent", "-", True, st.phase, role, ";".join(map(str, st.neighbours)),
                                     st.speed_m_s, dist, age[vid - 1]))
        return rows

    def run(self) -> int:
        o = self.o
        self.bus = swarmbus.Bus(o.name, self.ids, o.endpoints)
        signal.signal(signal.SIGINT, lambda *_: setattr(self, "stop_reason", "interrupted"))
        signal.signal(signal.SIGTERM, lambda *_: setattr(self, "stop_reason", "interrupted"))
        t0 = start_wall = None                       # the earliest formation start heard: vehicle clock, Unix s
        recorded = -math.inf                         # the last formation time recorded
        dt_wall = 1.0 / (o.rate_hz * o.time_scale)
        started = time.monotonic()
        try:
            while self.stop_reason is None:
                now = time.time()
                latest, state, age = self._snapshot(now)
                starts = [st.start_wall_s for st in latest.values() if st.start_wall_s is not None]
                if starts and (start_wall is None or min(starts) < start_wall):
                    if start_wall is None:
                        self.view.note(f"formation phase started, {len(latest)} vehicles heard")
                    start_wall = min(starts)
                    t0 = self._vehicle_of(start_wall)
                t = None if t0 is None else self.clock.now() - t0
                if t is not None and t > recorded:            # the pacing may hold the clock back
                    self._record(latest, state, age, t)
                    recorded = t
                    if any(st.arrived for st in latest.values()):
                        self.t_arrival = t
                        self.view.note(f"arrived at t = {t:.1f} s (as an agent judged)")
                        break
                target = np.asarray(self.s.target.position_at(t or 0.0), dtype=float)
                self.view.update(lambda: self._rows(latest, age, target),
                                 f"gcs-swarm watch {o.name} | formation t={'-' if t is None else f'{t:.1f}'} s | "
                                 f"{int(np.sum(age <= o.stale_s))} of {len(self.ids)} heard",
                                 summary=None if t is None else lambda: self._formation(latest, state, target))
                self.stop_reason = self._silence(latest, age, time.monotonic() - started)
                time.sleep(max(0.0, dt_wall - (time.time() - now)))
            self.view.close()
            return self._write(latest)
        finally:
            self.bus.close()

    def _formation(self, latest, state, target) -> liveview.Formation:
        return liveview.formation(state.position_m, self._neighbours(latest, np.ones(len(self.ids), dtype=bool)),
                                  self.s, target)

    def _neighbours(self, latest, use) -> np.ndarray:
        """(N, 2) column indices of the neighbours each vehicle published (−1: none, or not ``use``d)."""
        neighbours = np.full((len(self.ids), 2), -1)
        for vid, st in latest.items():
            if use[vid - 1]:
                ids = [j - 1 for j in st.neighbours][:2]
                neighbours[vid - 1, :len(ids)] = ids
        return neighbours

    def _silence(self, latest, age, waited_wall_s: float) -> str | None:
        """Why to stop listening, or None: nothing heard within wait_s wall seconds (the agents' processes
        are still starting: not vehicle time), or the swarm heard, then silent for silence_s vehicle seconds."""
        if not latest:
            return f"nothing heard within {self.o.wait_s:g} s" if waited_wall_s > self.o.wait_s else None
        return f"nothing heard for {self.o.silence_s:g} s" if age.min() > self.o.silence_s else None

    def _write(self, latest) -> int:
        flight = self.record.flight(self.t_arrival is not None, self.t_arrival)
        if flight is None:
            print(f"gcs-swarm watch: exit {EXIT_FAILED}: no formation heard ({self.stop_reason}); nothing written",
                  file=self.view.stream, flush=True)
            return EXIT_FAILED
        verdict = self.record.verdict(flight, self.s, self.ids)
        code = EXIT_RULE_BROKEN if verdict.broken else EXIT_OK if self.t_arrival is not None else EXIT_FAILED
        watch = {"swarm": self.o.name, "ids": self.ids, "stopped": self.stop_reason,
                 "formation_start_boot_s": {vid: st.start_boot_s for vid, st in latest.items()
                                            if st.start_boot_s is not None},
                 "time_scale": self.o.time_scale, "rate_hz": self.o.rate_hz, "bus": self.bus.stats(),
                 "rules_broken": list(verdict.broken), "exit_code": code}
        if self.o.log_dir is None:
            print(json.dumps(watch, indent=2), file=self.view.stream, flush=True)
            return code
        out = Path(self.o.log_dir)
        summary = runlog.write_run(out, flight, self.s, self.o.scheme, 0, figure=self.o.figure,
                                   replay_html=self.o.figure)
        summary["watch"] = watch
        runlog.write_metrics(out, summary)
        self.view.note(f"wrote {out}/" + ", ".join(name for name in runlog.OUTPUTS if (out / name).exists()))
        print(f"gcs-swarm watch: exit {code}: " + ("RULES BROKEN: " + "; ".join(verdict.broken) if verdict.broken
                                                   else f"rules kept ({verdict.figures})"),
              file=self.view.stream, flush=True)
        return code


def add_arguments(p) -> None:
    p.add_argument("--config", required=True, help="the scenario the swarm flies")
    p.add_argument("--scheme", choices=[s.value for s in Scheme], default=Scheme.FREE_LEADER.value,
                   help="the scheme the agents fly (for the record)")
    p.add_argument("--vehicles", type=int, default=7, help="the swarm's ids are 1..N")
    p.add_argument("--swarm", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to join (default: peers found by multicast scouting)")
    p.add_argument("--swarm-name", default="swarm", help="the swarm's name on the bus")
    p.add_argument("--rate", type=float, default=10.0, help="records per vehicle second")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="K", help="vehicle s per wall s (--speedup)")
    p.add_argument("--stale", type=float, default=1.5, metavar="S", help="a state older than S vehicle s is stale")
    p.add_argument("--silence", type=float, default=60.0, metavar="S",
                   help="the swarm heard, then nothing for S vehicle seconds: stop (default 60)")
    p.add_argument("--wait", type=float, default=120.0, metavar="S",
                   help="nothing heard within S wall seconds of the start: stop (default 120)")
    p.add_argument("--log", metavar="DIR", help="run directory: trajectory.csv, metrics.json, figure")
    p.add_argument("--no-figure", action="store_true", help="skip trajectories.png and replay.html")
    p.add_argument("--plain", action="store_true", help="plain log lines even on a terminal")


def options(args, scenario) -> Options:
    if not (args.rate > 0 and args.time_scale > 0 and args.vehicles >= 1):
        raise ValueError("--rate, --time-scale and --vehicles must be > 0")
    return Options(scenario, Scheme(args.scheme), args.vehicles, args.swarm_name, tuple(args.swarm), args.rate,
                   args.time_scale, args.stale, args.silence, args.wait, args.log, not args.no_figure,
                   False if args.plain else None)
