"""``gcs-swarm agent``: the guidance of one aircraft, run beside its own autopilot (a companion computer).

An agent is the bridge's ``Mission`` over one vehicle: the same preflight, envelope read, launch, adapters,
formation tick and exit actions, commanding only its own autopilot. The rest of the swarm it knows from the
swarm bus (``gcs.live.swarmbus``): each tick it publishes its own state and turns the newest state heard from
every other vehicle into the same ``VehicleState`` rows the bridge's telemetry holds, so the formation tick
(``gcs.study.formation.from_telemetry``: the same ``guidance.step``, ghost circles for stale vehicles,
failover of the fixed scheme's leader) runs unchanged over all N vehicles; the agent flies its own row.

The lifecycle has no leader process:

- each agent launches its own vehicle; at its guided mode it waits (hovers) and publishes ``ready``;
- it starts the formation when it has heard every expected vehicle ready, or, ``start_timeout_s`` after it
  was ready, with those it hears (said in the log); an agent that hears a formation start already published
  (another's ``start_wall_s``) flies by the earliest one heard, so the target's clock is the same for all,
  and a restarted agent rejoins the formation under way;
- the fixed scheme's graph is built on the positions every agent published at its start (``start_m``), so all
  agents build the same graph;
- the swarm has arrived when an agent judges so from the states it hears, or hears one that did; then its
  ``on_arrival`` action. Its own link lost, Ctrl-C, an error: ``on_exit`` for its own vehicle.
"""
import asyncio
import json
import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from . import liveview, swarmbus
from .mission import Mission, MissionError, Options
from ..guidance.control import Scheme
from ..guidance import model
from ..guidance.envelope import Envelope
from ..mavlink import plausibility
from ..mavlink.refusals import Refusals
from ..mavlink.telemetry import LocalFrame, Telemetry
from ..study import formation, runlog

log = logging.getLogger(__name__)
LINGER_WALL_S = 0.5               # the last state (arrived, held) is still published this long after the end


@dataclass(frozen=True)
class Swarm:
    vehicle_id: int                   # this aircraft's identity on the bus
    vehicles: int                     # the swarm's ids are 1..vehicles
    name: str = "swarm"
    endpoints: tuple = ()             # Zenoh endpoints to join (--swarm); none: multicast scouting
    start_timeout_s: float = 30.0     # ready this long without hearing everybody ready: start with those heard
    bus_loss: float = 0.0             # received states dropped at random (tests of a lossy mesh)


class Agent(Mission):
    def __init__(self, o: Options, swarm: Swarm, stream=None):
        if len(o.sysids) != 1:
            raise ValueError("an agent commands exactly one autopilot")
        if not 1 <= swarm.vehicle_id <= swarm.vehicles:
            raise ValueError(f"vehicle id {swarm.vehicle_id} is not within 1..{swarm.vehicles}")
        super().__init__(o, stream)
        self.swarm = swarm
        self.sysid = self.sysids[0]
        self.ids = list(range(1, swarm.vehicles + 1))
        self.me = self.ids.index(swarm.vehicle_id)
        self.pending = None                   # its setpoints in its response lag, from the formation start
        origin = self.s.origin
        self.others = Telemetry(self.ids, LocalFrame(origin.lat_deg, origin.lon_deg, "ardupilot"))
        for v in self.others.vehicles.values():
            v.position_m = np.full(2, np.nan)        # never heard: no position (formation.step avoids none)
        self.start_wall_s = None
        self.start_m = None                          # (N, 2) positions at the formation start, NaN where unknown
        self.ready_at = None
        self.bus = None
        self.gate = plausibility.Limits(self.s.parameters.envelope.speed_max_m_s)
        self.implausible = Refusals("swarm state")
        self._judged = {}                            # id → time_boot of the last state put through the gate

    # --- the bus ---
    def _wall_of(self, vehicle_t: float) -> float:
        return time.time() - self.clock.wall(self.clock.now() - vehicle_t)

    def _vehicle_of(self, wall_s: float) -> float:
        return self.clock.now() - max(time.time() - wall_s, 0.0) * self.clock.scale

    def _hear(self) -> dict:
        """The newest state of every other vehicle into ``self.others`` (its age from the fix's wall time),
        through the same plausibility gate as the bridge's telemetry (``gcs.mavlink.plausibility``: the time of
        its fix must advance, it cannot have moved or climbed farther than the envelope allows); → id → State
        (refused ones too: their phase and formation start still count)."""
        heard = {}
        for vid, (st, heard_wall_s) in list(self.bus.latest.items()):
            if vid == self.swarm.vehicle_id:
                continue
            heard[vid] = st
            v = self.others.vehicles[vid]
            if self._judged.get(vid) == st.boot_s:
                continue                                 # nothing new since the last tick
            self._judged[vid] = st.boot_s
            fix = plausibility.Fix(st.boot_s, heard_wall_s * self.clock.scale, *st.position_m, st.alt_m,
                                   st.speed_m_s)
            why = plausibility.refusal(v.fix, fix, self.gate)
            if why is not None:
                self.implausible.add(vid, self.clock.now(), why)
                continue
            v.fix, v.position_m, v.alt_rel_m = fix, np.array(st.position_m), st.alt_m
            v.heading_rad, v.speed_m_s = st.heading_rad, st.speed_m_s
            v.position_at, v.time_boot_s = self._vehicle_of(st.fix_wall_s), st.boot_s
        return heard

    def _publish(self) -> None:
        own = self.telemetry.vehicles[self.sysid]
        if own.position_m is None:
            return
        state = swarmbus.State(self.swarm.vehicle_id, self.phase[self.sysid], self._wall_of(own.position_at),
                               own.time_boot_s, tuple(own.position_m), own.alt_rel_m,
                               own.heading_rad if math.isfinite(own.heading_rad) else 0.0, own.speed_m_s,
                               arrived=self.t_arrival is not None)
        if self.t0 is not None:
            tick = self.last_tick
            nb = tick.neighbors[self.me] if tick is not None else ()
            state = state._replace(start_wall_s=self.start_wall_s, start_m=tuple(self.start_m[self.me]),
                                   start_boot_s=self.start_boot_s[self.sysid],
                                   neighbours=tuple(self.ids[j] for j in nb if j >= 0),
                                   leader=bool(tick is not None and tick.leader[self.me]),
                                   turn_rate_rad_s=float(tick.turn_rate_rad_s[self.me]) if tick is not None else 0.0)
        else:
            e = self.vehicle_envelopes.get(self.sysid)
            if e is not None:
                state = state._replace(envelope=(e.speed_min_m_s, e.speed_max_m_s, e.turn_rate_max_rad_s,
                                                 e.lateral_accel_max_m_s2, e.longitudinal_accel_max_m_s2))
        self.bus.publish(state)

    # --- the tick ---
    def _tick(self, now: float) -> None:
        own = self.telemetry.vehicles[self.sysid]
        self.others.vehicles[self.swarm.vehicle_id] = own
        heard = self._hear()
        silent_s = math.inf if own.heard_at is None else now - own.heard_at     # anything counts, not a position
        if self.phase[self.sysid] not in ("wait", "hold") and silent_s > self.o.link_timeout_s:
            raise MissionError(f"link lost: nothing heard from vehicle {self.sysid} for {silent_s:.1f} s")
        self._publish()
        if self.phase[self.sysid] == "hold":
            return
        if self.t0 is None:
            self._wait_for_swarm(now, heard)
        else:
            self._formation_tick(now, heard)

    def _guide(self, now: float, scheme: Scheme, target, topology, guided):
        """formation.from_telemetry over the whole swarm as heard; guided: whom the guidance may count on to
        follow it (the others are avoided along their nose for the horizon, as the bridge avoids them). Its own
        vehicle is planned through the setpoints it gave (``pending``: the response lag, a hover's told course),
        the others as they fly."""
        return formation.from_telemetry(self.s, scheme, self.others, self.ids, now, target, topology, self.o.stale_s,
                                        self.ghost_horizon_s, self.o.predict, guided=guided, pending=self.pending)

    def _wait_for_swarm(self, now: float, heard: dict) -> None:
        """Ready: hover (a plane flies the guidance toward the target, every other vehicle avoided); start the
        formation on everybody heard ready, on a start heard, or after start_timeout_s."""
        ap = self.autopilots.get(self.sysid)
        if self.phase[self.sysid] != "ready" or not ap.guided:
            return
        if ap.hovers:
            ap.send_wait(self.s.altitude_m)
        else:
            _, tick, _ = self._guide(now, Scheme.FREE_LEADER, self._target(0.0), None,
                                     [k == self.me for k in range(len(self.ids))])
            self._send_own(tick)
        self.ready_at = now if self.ready_at is None else self.ready_at
        fresh = {vid for vid, st in heard.items() if self.others.vehicles[vid].age_s(now) <= self.o.stale_s}
        ready = {vid for vid in fresh if heard[vid].phase in ("ready", "formation")} | {self.swarm.vehicle_id}
        starts = [st.start_wall_s for st in heard.values() if st.start_wall_s is not None]
        if starts:
            self._join_formation(now, min(starts), heard, "joining the formation started by another agent")
        elif len(ready) == len(self.ids):
            self._join_formation(now, self._wall_of(now), heard, "every vehicle heard ready")
        elif now - self.ready_at > self.swarm.start_timeout_s:
            missing = ", ".join(str(i) for i in self.ids if i not in ready)
            self._join_formation(now, self._wall_of(now), heard,
                                 f"{self.swarm.start_timeout_s:g} s ready without hearing vehicle(s) {missing}: "
                                 f"starting with the {len(ready)} heard ready")

    def _join_formation(self, now: float, start_wall_s: float, heard: dict, why: str) -> None:
        for vid, st in heard.items():
            if st.envelope is not None:
                try:
                    self.vehicle_envelopes[vid] = Envelope(*st.envelope)
                except ValueError:
                    log.warning("vehicle %d published an impossible envelope %s: ignored", vid, st.envelope)
        self._fly_within_envelopes()
        position, _, _ = self.others.arrays(self.ids)
        self.start_m = position.copy()
        for vid, st in heard.items():
            if st.start_m is not None:
                self.start_m[self.ids.index(vid)] = st.start_m
        self.start_wall_s = start_wall_s
        self.t0 = self._vehicle_of(start_wall_s)
        self.start_boot_s = {self.sysid: self.telemetry.vehicles[self.sysid].time_boot_s}
        self.phase[self.sysid] = "formation"
        # its own setpoints through its autopilot's response lag, as the bridge's (the others: as they fly)
        self.pending = model.Delay(model.State(*self.others.arrays(self.ids)), self.s.parameters.response_lag_s,
                                   history_s=self.o.stale_s)
        self.recorder.start(self.s.parameters, self.o.scheme, self.ids, [self.sysid if k == self.me else None
                                                                         for k in range(len(self.ids))],
                            self.o.predict, self.o.stale_s, self.ghost_horizon_s, self.pending)
        self.view.note(f"formation phase: {self.o.scheme.value}, vehicle {self.swarm.vehicle_id} of "
                       f"{len(self.ids)} ({why})")

    def _topology(self, heard: dict, position_m) -> formation.FixedGraph | None:
        """The fixed scheme's graph on the start positions every agent published (its own, where not heard:
        the position when first seen), the same for every agent."""
        if self.o.scheme is not Scheme.FIXED_LEADER:
            return None
        for vid, st in heard.items():
            if st.start_m is not None:
                self.start_m[self.ids.index(vid)] = st.start_m
        unknown = ~np.isfinite(self.start_m).all(axis=1)
        self.start_m[unknown] = position_m[unknown]
        return formation.initial_topology(self.s, self.o.scheme, self.start_m)

    def _formation_tick(self, now: float, heard: dict) -> None:
        if self.arrival.done():
            return
        starts = [st.start_wall_s for st in heard.values() if st.start_wall_s is not None]
        if starts and min(starts) < self.start_wall_s:     # an earlier start heard: every agent flies by it
            self.start_wall_s, self.t0 = min(starts), self._vehicle_of(min(starts))
        t = now - self.t0
        if any(st.arrived for st in heard.values()):       # another agent saw the swarm arrive: so did we, and
            self.t_arrival = t                              # this tick neither guides nor is recorded (its replay
            self.arrival.set_result(t)                      # could not know what was heard)
            return
        target = self._target(t)
        position, _, _ = self.others.arrays(self.ids)
        ours = self.sysid in self._commandable()
        guided = [ours if k == self.me else vid in heard and heard[vid].phase == "formation"
                  for k, vid in enumerate(self.ids)]
        topology = self._topology(heard, position)
        state, tick, arrived = self._guide(now, self.o.scheme, target, topology, guided)
        own = (np.arange(len(self.ids)) == self.me) & tick.fresh
        gave = (np.where(own, tick.heading_rad, state.heading_rad), np.where(own, tick.speed_m_s, state.speed_m_s))
        self.pending.give(now, *gave)
        self.recorder.tick(now, t, self.others, self.ids, guided, topology, gave)
        self.record.add(t, state, tick, target, self.others.current(self.ids, now, self.o.stale_s))
        self.last_tick = tick
        if tick.filtered is not None:
            self._note_held(t, [self.sysid], tick.filtered.held_still[self.me:self.me + 1])
        if arrived:
            self.t_arrival = t
            self.arrival.set_result(t)
            return
        if t > self.s.arrival.time_limit_s:
            raise MissionError(f"time limit: no arrival within {self.s.arrival.time_limit_s:.0f} s")
        self._send_own(tick)
        self._regain_guided(now)

    def _send_own(self, tick) -> None:
        if tick.fresh[self.me]:
            self.autopilots[self.sysid].send_setpoint(float(tick.heading_rad[self.me]), float(tick.speed_m_s[self.me]),
                                                      self.s.altitude_m, float(tick.turn_rate_rad_s[self.me]),
                                                      formation.plan_of(tick, self.me))

    # --- view, logs, run ---
    def _title(self, now) -> str:
        t = "-" if self.t0 is None else f"{now - self.t0:.1f}"
        heard = sum(self.others.vehicles[i].age_s(now) <= self.o.stale_s for i in self.ids)
        return (f"gcs-swarm agent {self.swarm.vehicle_id} ({self.swarm.name}) {self.o.scheme.value} | formation t={t} s"
                f" | {heard} of {len(self.ids)} vehicles heard")

    def _seen(self):
        return self.others, self.ids

    def _rows(self, now):
        v, ap, tick = self.telemetry.vehicles[self.sysid], self.autopilots.get(self.sysid), self.last_tick
        role = nbrs = ""
        if tick is not None and self.phase[self.sysid] == "formation":
            role = "stale" if not tick.fresh[self.me] else ("leader" if tick.leader[self.me] else "follower")
            nbrs = ";".join(str(self.ids[j]) for j in tick.neighbors[self.me] if j >= 0)
        target = self._target(0.0 if self.t0 is None else now - self.t0)
        dist = float(np.linalg.norm(v.position_m - target)) if v.position_m is not None else math.nan
        return [liveview.Row(self.swarm.vehicle_id, ap.name if ap else "?", ap.mode if ap else "?", v.armed,
                             self.phase[self.sysid], role, nbrs, v.speed_m_s, dist, v.age_s(now))]

    def _write_logs(self, log_dir, flight, code, exit_modes, verdict):
        """agent.json always; with a formation flown, the run directory of the swarm as this agent heard it
        (trajectory.csv, metrics.json with the same ``agent`` summary, scenario.yaml; no figure)."""
        summary = {"agent": {"vehicle_id": self.swarm.vehicle_id, "swarm": self.swarm.name, "sysid": self.sysid,
                             "flavour": getattr(self.autopilots.get(self.sysid), "name", None), "exit_code": code,
                             "reason": self.reason, "exit": exit_modes, "formation_start_wall_s": self.start_wall_s,
                             "formation_start_boot_s": self.start_boot_s.get(self.sysid), "t_arrival": self.t_arrival,
                             "rules_broken": list(verdict.broken) if verdict is not None else [],
                             "commands_sent": self.commands.sent, "bus": self.bus.stats(),
                             "guided_regained": self.regain.count.get(self.sysid, 0),
                             "held_still_max_s": round(self.still.longest_s.get(self.sysid, 0.0), 3),
                             "implausible_states": self.implausible.counts,
                             "implausible_fixes": self._per_vehicle(self.telemetry.implausible),
                             "foreign_source_frames": self._per_vehicle(self.links.sources.foreign)}}
        if log_dir is None:
            return summary
        (log_dir / "agent.json").write_text(json.dumps(summary, indent=2, default=str) + "\n", encoding="utf-8")
        if flight is None:
            return summary
        run = runlog.write_run(log_dir, flight, self.s, self.o.scheme, self.o.seed, figure=False)
        run.update(summary)
        runlog.write_metrics(log_dir, run)
        return run

    async def run(self) -> int:
        self.bus = swarmbus.Bus(self.swarm.name, self.ids, self.swarm.endpoints, self.swarm.bus_loss,
                                seed=self.o.seed * 1000 + self.swarm.vehicle_id)
        try:
            code = await super().run()
            end = time.monotonic() + LINGER_WALL_S
            while time.monotonic() < end:            # those still flying hear our arrival and our hold
                self._publish()
                await asyncio.sleep(0.05)
            return code
        finally:
            self.bus.close()


def fly(o: Options, swarm: Swarm, stream=None) -> int:
    """Run one agent to its end; the exit code."""
    return asyncio.run(Agent(o, swarm, stream).run())


def add_arguments(p) -> None:
    from .flyargs import add_flight_arguments
    p.add_argument("--connect", required=True, metavar="URL",
                   help="this aircraft's autopilot (a serial port /dev/ttyAMA0,921600, udpin:0.0.0.0:14550, tcp:H:P)")
    p.add_argument("--sysid", type=int, default=1, help="its autopilot's sysid (default 1)")
    p.add_argument("--id", type=int, dest="vehicle_id", help="its vehicle id on the swarm bus, 1..N "
                   "(default: the sysid)")
    add_flight_arguments(p, log_help="this agent's directory: flight.tlog (its own link), agent.json (its outcome); "
                         "once a formation flew, the swarm as this agent heard it: trajectory.csv, metrics.json "
                         "(with the agent.json summary), scenario.yaml")
    p.add_argument("--swarm", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of a peer or router to join, e.g. tcp/10.0.0.1:7447 (repeatable; default: "
                        "peers found by multicast scouting on the LAN)")
    p.add_argument("--swarm-name", default="swarm", help="the swarm's name on the bus (default: swarm)")
    p.add_argument("--start-timeout", type=float, default=30.0, metavar="S",
                   help="ready this long without hearing every vehicle ready: start with those heard")
    p.add_argument("--bus-loss", type=float, default=0.0, metavar="P",
                   help="drop this fraction of received swarm states at random (to test a lossy mesh)")


def options(args, scenario) -> tuple[Options, Swarm]:
    from .flyargs import options as flight_options
    if args.sysids is not None:
        raise ValueError("an agent takes --sysid and --vehicles N, not --sysids")
    if not 1 <= args.sysid <= 255:
        raise ValueError(f"--sysid must lie within 1..255, got {args.sysid}")
    args.connect = [args.connect]
    vehicles = args.vehicles or 7
    o = flight_options(args, scenario)
    vehicle_id = args.vehicle_id if args.vehicle_id is not None else args.sysid
    if not 1 <= vehicle_id <= vehicles:
        raise ValueError(f"--id {vehicle_id} is not within 1..{vehicles} (--vehicles)")
    if not 0.0 <= args.bus_loss < 1.0:
        raise ValueError(f"--bus-loss must lie in [0, 1), got {args.bus_loss}")
    swarm = Swarm(vehicle_id, vehicles, args.swarm_name, tuple(args.swarm), args.start_timeout, args.bus_loss)
    return replace(o, sysids=(args.sysid,)), swarm
