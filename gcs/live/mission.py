"""A live flight's lifecycle over MAVLink: preflight → launch (mode, arm, take-off) → formation loop → hold.

One asyncio loop does everything: the links' readers feed telemetry and ACKs; one pump sends the GCS
heartbeat (1 Hz), the setpoints and the live view; each vehicle's launch is a coroutine.

The formation tick follows the telemetry (``gcs.ticks``).

A vehicle that cannot launch (no heartbeat or no usable position within ``wait_s`` of the start; two sources
claiming its sysid; a plane whose departure path is not clear, or
any vehicle not airborne, after ``arm_timeout_s``; not at altitude after ``climb_timeout_s``; its guided mode
refused) is left out: held if airborne, disarmed on the ground, avoided where it is reported; the formation
starts without it while at least ``min_vehicles`` can fly, and the mission stops when fewer can.

Ctrl-C, a lost link (nothing at all heard from any vehicle for ``link_timeout_s``: a booting autopilot that
has no position yet still speaks) or any error → the ``on_exit`` action for every vehicle, then a non-zero
exit; a vehicle far outside the scenario (a wrong ``origin:``) stops the launch before anything is armed,
EXIT_CONFIG. A flight
whose record (the telemetry the guidance flew on) broke a rule — two vehicles closer than d_safety, one inside
an obstacle or outside the fence — ends with EXIT_RULE_BROKEN, the worst figures on the last line. Only the
expected sysids are ever commanded.
"""
import asyncio
import json
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import liveview, obedience, regain, rules
from ..study import formation
from ..study import metrics, recorder, runlog
from ..guidance.control import Scheme
from ..guidance import model, safety
from ..guidance.envelope import Envelope
from ..mavlink import autopilots, traffic
from ..mavlink.clock import Clock
from ..mavlink.commands import Commands
from ..mavlink.links import LinkError, Links
from ..mavlink.plausibility import Limits
from ..mavlink.stats import Stats
from ..mavlink.telemetry import REFUSAL_TEXTS, LocalFrame, Telemetry
from ..guidance.model import State
from ..scenario import MIN_VEHICLES, Scenario
from ..study.simulate import Flight
from .launch import FrameError, Launch, MissionError
from .ticks import HeldSetpoints, HeldStill, TickSchedule

log = logging.getLogger(__name__)
EXIT_OK, EXIT_FAILED, EXIT_CONFIG, EXIT_RULE_BROKEN, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
TIMESYNC_PERIOD_S = 5.0           # a TIMESYNC request this often (its best round trip of the last 8 is the delay)
ACTIONS = ("hold", "rtl", "land")
FAILED_TICKS_MAX = 10              # ticks failing in a row (a defect, not a bad frame): every vehicle is held


@dataclass(frozen=True)
class Options:
    connect: tuple
    sysids: tuple
    scenario: Scenario
    scheme: Scheme = Scheme.FREE_LEADER
    rate_hz: float = 10.0
    position_rate_hz: float | None = None     # GLOBAL_POSITION_INT asked at this rate (None: rate_hz)
    time_scale: float = 1.0           # vehicle seconds per wall second (the simulator's --speedup)
    sysid: int = 254                  # our own identity
    compid: int = 190
    on_arrival: str = "hold"
    on_exit: str = "hold"
    wait_s: float = 120.0             # from the start, for every vehicle's heartbeat and usable position
    arm_timeout_s: float = 120.0      # each vehicle's launch (mode, arm, take-off) until it climbs
    climb_timeout_s: float = 120.0
    min_vehicles: int | None = None   # fewer can fly: the mission stops (None: MIN_VEHICLES, or all if fewer)
    stale_s: float = 1.5              # telemetry older than this: no setpoints, avoided where last seen
    setpoint_timeout_s: float | None = None   # set each vehicle's own timeout on setpoints to this at preflight
    #                                           (None: safety.LIVE_HOLD_STEPS periods, the filter's checked hold)
    ghost_horizon_s: float | None = None      # a stale vehicle may fly its last velocity this long
    #                                           (formation.ghosts); None: formation.ghost_horizon_s
    predict: bool = True              # guide from positions predicted by the sample's age + the uplink delay
    signing_key: bytes | None = None  # MAVLink 2 signing: sign everything sent
    require_signed: bool = False      # and ignore unsigned telemetry
    link_timeout_s: float = 5.0       # nothing from any vehicle this long: the link is lost
    log_dir: str | None = None
    stats_path: str | None = None     # --stats FILE: formation-loop timing (gcs.mavlink.stats)
    figure: bool = True
    seed: int = 0                     # for the record (the start positions of a simulator run)
    tty: bool | None = None


@dataclass
class Record:
    """The formation phase as the guidance saw it, one entry per tick (the simulate contract)."""

    rows: dict = field(default_factory=lambda: {k: [] for k in ("t", "p", "psi", "v", "nb", "leader", "turn", "tgt")})
    filtered: list = field(default_factory=list)     # the safety filter's Report of each tick (filter on)
    current: list = field(default_factory=list)      # (N,) each tick: whose position is known (``add``)

    def add(self, t, state: State, tick: formation.Tick, target, current=None) -> None:
        """One tick; current (N,): whose telemetry is current (``Telemetry.current``; default every one's). A
        stale vehicle's row holds its last sample, not where it is: the verdict judges only current rows."""
        for k, value in zip(self.rows, (t, state.position_m, state.heading_rad, state.speed_m_s, tick.neighbors,
                                        tick.leader, tick.turn_rate_rad_s, target)):
            self.rows[k].append(np.array(value, copy=True))
        self.current.append(np.ones(len(tick.fresh), bool) if current is None else np.array(current, dtype=bool))
        if tick.filtered is not None:
            self.filtered.append(tick.filtered)

    def verdict(self, flight: Flight, s, sysids) -> rules.Verdict:
        """The rules over the record (``rules.judge``), each vehicle judged where its position was known."""
        return rules.judge(flight, s, sysids, np.stack(self.current))

    def flight(self, arrived: bool, t_arrival) -> Flight | None:
        r = self.rows
        if not r["t"]:
            return None
        return Flight(np.array(r["t"]), np.stack(r["p"]), np.stack(r["psi"]), np.stack(r["v"]),
                      np.stack(r["nb"]).astype(int), np.stack(r["leader"]), np.stack(r["turn"]), np.stack(r["tgt"]),
                      arrived, t_arrival,
                      safety.Report(*map(np.stack, zip(*self.filtered))) if self.filtered else None)


class Mission(Launch):
    def __init__(self, o: Options, stream=None):
        if o.on_arrival not in ACTIONS or o.on_exit not in ACTIONS:
            raise ValueError(f"actions are {ACTIONS}")
        # each vehicle's own timeout bounds how long it flies one setpoint: by default the hold the filter checks
        self.setpoint_timeout_s = o.setpoint_timeout_s or safety.LIVE_HOLD_STEPS / o.rate_hz
        self.o, self.s = o, formation.live(o.scenario, rate_hz=o.rate_hz)
        self.sysids = sorted(set(o.sysids))
        self.view = liveview.LiveView(stream, o.tty)
        self.autopilots: dict[int, autopilots.Autopilot] = {}
        self.phase = {s: "wait" for s in self.sysids}
        self.left_out = {}                        # sysid → why it cannot fly this mission
        self.members = self.sysids                # the formation's columns: every vehicle with a position
        self.stood_down = set()                   # left out and held or disarmed (no exit action then)
        self.unguided = set()                     # in the formation but out of their guided mode
        self.regain = regain.Regain(self.setpoint_timeout_s, retry_s=1.0)   # those the ground's lateness put out
        self.obedience = None                     # obedience.Obedience over the members, from the formation start
        self.uncontrolled = {}                    # sysid → [[from, until or None], …] formation s: not obeying
        self.departing = set()                    # planes cleared to take off (gcs.guidance.departure)
        self.loiters = {}                         # ... and where each will circle in its TAKEOFF (centre, radius)
        self.departure_noted = set()              # planes whose wait for a clear departure path was noted
        self.position_rate_hz = o.position_rate_hz or o.rate_hz
        self.position_ages_s = []                 # of the fresh positions each formation tick guided from
        self.position_interval = {}               # sysid → the position interval last asked by the radio's back-off
        self.refusal_noted = {}                   # sysid → the last refusal noted (each new one is noted once)
        self.warned = {}                          # sysid → what it said last on the screen (a repeat: the log)
        self.envelope_noted = set()               # envelope reads noted (one several vehicles give: once)
        self.ready_by = math.inf                  # vehicle clock: --wait's end (set at preflight)
        self.identified_at = math.inf             # vehicle clock: a second source for a sysid has shown by then
        self.min_vehicles = min(o.min_vehicles or MIN_VEHICLES, len(self.sysids))
        self.watchers = []                        # (condition, future): resolved from on_message
        self.record = Record()
        self.t0 = None                            # vehicle clock at the start of the formation phase
        self.start_boot_s = {}
        self.topology = None
        self.vehicle_envelopes: dict[int, Envelope | None] = {}   # what each vehicle's parameters say it can do
        self.envelopes_flown = None       # (the vehicles whose envelope is flown, hovers) once one is
        self.last_tick = None
        self.arrival = None                       # future: formation time of arrival
        self.t_arrival = None
        self.reason = ""
        self.flight_task = None
        self.stats = None                         # Stats when --stats is given
        self._latency = None                      # the last formation tick's latencies (vehicle s), for stats
        self.ticks = None                         # TickSchedule, with the clock
        self.held = HeldSetpoints(o.rate_hz, safety.LIVE_HOLD_STEPS)   # how long the formation's setpoints were held
        self.still = HeldStill()                  # how long the safety filter held each vehicle still
        self.ghost_horizon_s = (o.ghost_horizon_s if o.ghost_horizon_s is not None else
                                formation.ghost_horizon_s(self.setpoint_timeout_s, o.stale_s))

    # --- incoming ---
    def _on_message(self, msg, link_index) -> bool:
        """Handle one message; True when the formation tick it completes is due now (the links then stop
        reading, so that the tick starts before the rest of the socket's backlog is parsed)."""
        kind = msg.get_type()
        if kind == "COMMAND_ACK":
            if msg.get_srcSystem() in self.telemetry.expected:
                self.commands.on_ack(msg)
            return False
        if kind == "RADIO_STATUS" and msg.get_srcSystem() == traffic.RADIO_SYSID:
            self._on_radio(msg, link_index)
            return False
        now = self.clock.now()
        v = self.telemetry.handle(msg, now)
        for watcher in list(self.watchers):
            condition, future = watcher
            if future.done():
                self.watchers.remove(watcher)
            elif condition():
                future.set_result(True)
                self.watchers.remove(watcher)
        if kind == "GLOBAL_POSITION_INT" and v is not None and v.position_at == now:
            return self.ticks.heard(v.sysid, now)
        return False

    async def when(self, condition, timeout_s: float, what: str) -> None:
        """Wait (vehicle time) until condition() holds, re-checked on every message; MissionError on timeout."""
        if condition():
            return
        future = asyncio.get_running_loop().create_future()
        self.watchers.append((condition, future))
        try:
            if not await self.clock.wait(future, timeout_s):
                raise MissionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        finally:
            future.cancel()                       # a no-op once resolved; the watcher list drops it

    def _on_statustext(self, sysid, severity, text) -> None:
        """The autopilot's own words: its refusals (PreArm, Arm, Preflight Fail) once each while they change
        (in the launch, with the refused step: ``_on_refusal``), warnings, and what it says in the launch, each
        unless it is what the vehicle said last (PX4's "Failsafe activated" at each offboard loss); the chatter of
        a boot (INFO and below) and the repeats only in the log."""
        refusal = text.startswith(REFUSAL_TEXTS)
        if refusal and self.phase[sysid] != "launch":
            self._on_refusal(sysid, text, retrying=False)
        elif (not refusal and (severity <= mavlink.MAV_SEVERITY_WARNING or self.phase[sysid] == "launch")
              and self.warned.get(sysid) != text):
            self.view.note(f"vehicle {sysid}: {text}")
            self.warned[sysid] = text
        else:
            log.info("vehicle %d: %s", sysid, text)

    def _on_refusal(self, sysid, text, retrying=True) -> None:
        """A refusal, noted when it differs from the vehicle's last one (a booting autopilot repeats it), and on
        the screen only for the first vehicle that gives it (a swarm booting together gives it N times; the
        others' go to the log)."""
        if self.refusal_noted.get(sysid) != text:
            line = f"vehicle {sysid}: {text}" + ("; retrying" if retrying else "")
            if text in self.refusal_noted.values():
                log.info("%s", line)
            else:
                self.view.note(line)
            self.refusal_noted[sysid] = text

    # --- the pump: heartbeat, setpoints, view, link watch ---
    async def _pump(self) -> None:
        due, next_heartbeat, next_timesync = self.clock.now(), -math.inf, -math.inf
        vs, failed = self.telemetry.vehicles, 0
        while True:
            self.clock.pace([(s, vs[s].time_boot_s, vs[s].position_at) for s in self.sysids])
            now = self.clock.now()
            if now >= next_heartbeat:
                self.links.broadcast(self.links.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                                     0, 0, mavlink.MAV_STATE_ACTIVE))
                next_heartbeat = now + 1.0
            if now >= next_timesync:
                self.links.broadcast(self.links.mav.timesync_encode(*self.telemetry.timesync_request(now)))
                next_timesync = now + TIMESYNC_PERIOD_S
            self.links.traffic.tick(now)
            on_telemetry, waiting = self.ticks.expect(vs, now)
            self._latency = None
            started = time.perf_counter()
            try:
                self._tick(now)
                failed = 0
            except MissionError as e:
                self._abort(str(e))
            except Exception as e:                # one bad tick does not end the loop; a run of them does
                failed += 1
                if failed == 1:
                    log.exception("formation tick failed")
                if failed >= FAILED_TICKS_MAX:
                    self._abort(f"the formation tick failed {failed} times in a row ({type(e).__name__}: {e})")
            if self.stats is not None and self._latency is not None:
                self.stats.tick(self.clock.wall(now - due), time.perf_counter() - started,
                                self.clock.wall(self._latency), on_telemetry)
            self.view.update(lambda: self._rows(now), self._title(now), summary=lambda: self._formation(now))
            due = await self.ticks.wait(now, due, waiting)

    def _abort(self, reason: str) -> None:
        if self.flight_task and not self.flight_task.done():
            self.reason = reason
            self.flight_task.cancel()

    def _tick(self, now: float) -> None:
        heard = [self.telemetry.vehicles[s].heard_at for s in self.sysids if s not in self.left_out]
        if self.autopilots and None not in heard and now - max(heard) > self.o.link_timeout_s:
            raise MissionError(f"link lost: nothing heard from any vehicle for {now - max(heard):.1f} s")
        if any(p == "hold" for p in self.phase.values()):
            return                                # exit actions under way: no more setpoints
        if self.t0 is None:
            self._wait_tick(now)
            return
        if self.arrival.done():
            return
        t = now - self.t0
        target = self._target(t)
        commandable = self._commandable()
        holding = np.array([s in commandable and self.obedience.uncontrolled[k] for k, s in enumerate(self.members)])
        guided = [s in commandable and not holding[k] for k, s in enumerate(self.members)]
        state, tick, arrived = formation.from_telemetry(self.s, self.o.scheme, self.telemetry, self.members, now,
                                                        target, self.topology, self.o.stale_s, self.ghost_horizon_s,
                                                        self.o.predict, guided=guided, pending=self.pending,
                                                        returning=[self.regain.returning(s, now) for s in self.members])
        fresh = tick.fresh
        hold_psi, hold_v = self._hold_setpoints(state)
        # a silent plane flies on what it was last told: so it is given that, and avoided along it (its ghost)
        flies_on = np.array([self.telemetry.vehicles[s].flies_on for s in self.members])
        gave = tuple(np.select([fresh, holding, flies_on], [told, held, last], seen)
                     for told, held, last, seen in zip((tick.heading_rad, tick.speed_m_s), (hold_psi, hold_v),
                                                       self.pending.given(), (state.heading_rad, state.speed_m_s)))
        self.pending.give(now, *gave)
        self.recorder.tick(now, t, self.telemetry, self.members, guided, self.topology, gave)
        self.record.add(t, state, tick, target, self.telemetry.current(self.members, now, self.o.stale_s))
        self.position_ages_s += [self.telemetry.vehicles[s].sample_age_s(now) for s, f in zip(self.members, fresh) if f]
        self.last_tick = tick
        self._note_held(t, self.members, () if tick.filtered is None else tick.filtered.held_still)
        if arrived:
            self.t_arrival = t
            self.arrival.set_result(t)
            return
        if t > self.s.arrival.time_limit_s:
            raise MissionError(f"time limit: no arrival within {self.s.arrival.time_limit_s:.0f} s")
        late = self.held.tick(now)
        if late is not None:
            log.warning("vehicle time ran %.2f s between two formation ticks (period %.2f s): setpoints held longer "
                        "than the safety filter checks them (a vehicle whose setpoint timeout the bridge set braked "
                        "at it); this machine does not keep --time-scale %g", late, self.held.dt, self.o.time_scale)
        if self.held.late_at == now:
            self.obedience.forget(now, self.held.gap_s)
        self._check_obedience(now, t, state, fresh | holding, holding & (hold_v == 0.0))
        self._send(tick, self.members, (holding, hold_psi, hold_v))
        self._regain_guided(now)
        if self.stats is not None:
            sent_at, vs = self.clock.now(), self.telemetry.vehicles
            self._latency = sent_at - np.array([vs[s].position_at for k, s in enumerate(self.members)
                                                if tick.fresh[k]])

    def _hold_setpoints(self, state: State):
        """What an uncontrolled vehicle is told, and judged against, until it obeys again: a vehicle that can
        hover a zero velocity, one that cannot the safety filter's backup loiter (ψ + π/2 at V_min)."""
        psi, v = safety.backup_setpoint(state.heading_rad, self.s.parameters.safety_rules)
        hovers = np.array([self.autopilots[s].hovers for s in self.members])
        return np.where(hovers, state.heading_rad, psi), np.where(hovers, 0.0, v)

    def _check_obedience(self, now: float, t: float, state: State, heard, hovering) -> None:
        """``obedience``: a vehicle that stops flying what it is told is said once per change and counted."""
        for k, uncontrolled, error, part, found in self.obedience.check(now, state, heard, self.pending, hovering):
            s = self.members[k]
            say = self.view.note if found == 1 else log.info           # the first time on the screen
            if uncontrolled:
                self.uncontrolled.setdefault(s, []).append([round(t, 2), None])
                how = (f"{error:.1f} m/s off what it is told (tolerance {self.obedience.tolerance_m_s[k]:.1f})"
                       if part is None else f"{part:.0%} of what it is told")
                say(f"vehicle {s}: flies {how}: uncontrolled, avoided along its nose and told to hold"
                    + (f" (found {found} times)" if found > 1 else ""))
            else:
                self.uncontrolled[s][-1][1] = round(t, 2)
                say(f"vehicle {s}: obeys again: back in the formation")

    def _commandable(self) -> set:
        """The formation's vehicles that take setpoints now: not left out, and in their guided mode by their last
        heartbeat. One that leaves it gets no setpoint, is avoided where it is and counts for no arrival until it
        is back, noted both ways; if the ground's lateness put it out (PX4's offboard loss) it is put back
        (``regain``), else (a pilot, another failsafe) it is not fought for."""
        ours = set()
        for s in self.members:
            if s in self.left_out:
                continue
            ap = self.autopilots[s]
            if ap.guided != (s not in self.unguided):
                if ap.guided:
                    say = log.info if self.regain.back(s) else self.view.note
                    say(f"vehicle {s}: back in {ap.mode}: guided again")
                elif note := self.regain.lost(ap, self.clock.now()):
                    n = self.regain.count[s]                     # the first time on the screen, the rest in the log
                    (self.view.note if n == 1 else log.info)(note + (f" ({n} times)" if n > 1 else ""))
                else:
                    self.view.note(f"vehicle {s}: in {ap.mode}, not {ap.guided_mode}: avoided where it is" +
                                   (" (the stop setpoint streamed)" if ap.mode == ap.lost_guided_mode else
                                    ", no setpoints"))
                (self.unguided.discard if ap.guided else self.unguided.add)(s)
            if ap.guided:
                ours.add(s)
        return ours

    def _note_held(self, t_s: float, sysids, held) -> None:
        """Say once of each vehicle the safety filter holds still longer than ``HeldStill.note_s``."""
        for s, held_s in self.still.tick(t_s, sysids, held):
            log.warning("vehicle %d held still for %.1f s by the safety filter", s, held_s)

    def _regain_guided(self, now: float) -> None:
        """``regain.Regain.tick``: the stop setpoint to each vehicle being put back, and its guided mode asked for."""
        self.regain.tick(now, self.autopilots, self.unguided - set(self.left_out), self.s.altitude_m,
                         lambda ap: self.commands.fire(ap.mode_step(ap.guided_mode).command))

    def _wait_tick(self, now: float) -> None:
        """Before the formation: a ready vehicle that can hover hovers; one that cannot (a plane) flies the
        guidance toward the target with the others that are ready and in its guided mode, avoiding every obstacle
        and the rest where they are, a plane still in its TAKEOFF also round the circle it flies there; then the
        formation starts once every vehicle not left out is ready in its guided mode, if enough are."""
        ready = [s for s in self.sysids if self.phase[s] == "ready"]
        for s in ready:
            if self.autopilots[s].hovers:
                self.autopilots[s].send_wait(self.s.altitude_m)
        movers = {s for s in ready if not self.autopilots[s].hovers and self.autopilots[s].guided}
        if movers:
            self._fly_within_envelopes()          # a plane flies its own envelope from the first setpoint
            seen = [s for s in self.sysids if self.telemetry.vehicles[s].position_m is not None]
            _, tick, _ = formation.from_telemetry(self.s, Scheme.FREE_LEADER, self.telemetry, seen, now,
                                                  self._target(0.0), None, self.o.stale_s, self.ghost_horizon_s,
                                                  self.o.predict, guided=[s in movers for s in seen],
                                                  grounded=[self._grounded(s) for s in seen],
                                                  loiters=self._takeoff_loiters(seen))
            self._send(tick, seen)
        flying = [s for s in self.sysids if s not in self.left_out]
        if len(flying) >= self.min_vehicles and all(self.phase[s] == "ready" and self.autopilots[s].guided
                                                    for s in flying):
            self._start_formation(now)

    def _send(self, tick, ids, hold=None) -> None:
        """Each fresh vehicle its setpoint. One still heard but whose telemetry froze (no trusted position) and
        that can hover is told to hold where it is, rather than fly its last setpoint blind until its guided
        timeout: a copter 40 m from an obstacle then stops 30 m short instead of braking inside it."""
        for k, s in enumerate(ids):
            ap = self.autopilots[s]
            if tick.fresh[k]:
                ap.send_setpoint(float(tick.heading_rad[k]), float(tick.speed_m_s[k]), self.s.altitude_m,
                                 float(tick.turn_rate_rad_s[k]), formation.plan_of(tick, k))
            elif hold is not None and hold[0][k]:          # uncontrolled: told to hold until it obeys again
                if ap.hovers:
                    ap.send_wait(self.s.altitude_m)
                else:
                    ap.send_setpoint(float(hold[1][k]), float(hold[2][k]), self.s.altitude_m)
            elif self.telemetry.vehicles[s].frozen and ap.hovers and ap.guided and s not in self.left_out:
                ap.send_wait(self.s.altitude_m)

    def _fly_within_envelopes(self) -> None:
        """From now on the guidance and every adapter fly the tighter of the scenario's envelope and each
        vehicle's known so far: the narrowest speed band and the smallest of each limit in the swarm; down to 0 m/s
        (the safety filter's backup a stop) when every vehicle can hover, as its flavour says (a multirotor; the
        scenario's ``hovers`` is for the offline study); each setpoint checked held ``formation.hold_periods``. At
        the formation start, and before it as soon as a plane flies the guidance."""
        known = {s: e for s, e in self.vehicle_envelopes.items() if e is not None and s not in self.left_out}
        flying = [ap for s, ap in self.autopilots.items() if s not in self.left_out]
        hovers, periods = all(ap.hovers for ap in flying), max(formation.hold_periods(flying), self.held.hold_steps)
        if (tuple(sorted(known.items())), hovers, periods) == self.envelopes_flown:
            return
        self.envelopes_flown = (tuple(sorted(known.items())), hovers, periods)
        envelope = replace(self.s.parameters, hovers=hovers).envelope
        for s, e in known.items():
            try:
                envelope = envelope.tighter(e)
            except ValueError:
                raise MissionError(f"vehicle {s} flies {e.speed_min_m_s:g}-{e.speed_max_m_s:g} m/s: no speed in "
                                   f"the band flown so far, {envelope.speed_min_m_s:g}-{envelope.speed_max_m_s:g} m/s"
                                   ) from None
        self.s = formation.live(replace(self.s, parameters=self.s.parameters.within(envelope)), periods, self.o.rate_hz)
        self.held.hold_steps = periods
        params = self.s.parameters
        for ap in self.autopilots.values():
            ap.limits = params
        self.view.note(f"envelope flown: {envelope}")
        if not params.speed_min_m_s <= params.speed_ref_m_s <= params.speed_max_m_s:
            self.view.note(f"speed_ref_m_s {params.speed_ref_m_s:g} lies outside the envelope's speed band")

    def _hold_note(self) -> str:
        """What bounds how long a vehicle flies one setpoint, against the hold the filter checks."""
        checked_s = self.held.hold_steps / self.o.rate_hz
        timed = {}
        for s, ap in sorted(self.autopilots.items()):
            if s not in self.left_out:
                set_here = ap.setpoint_timeout_param and (ap.timeout_brakes or self.o.setpoint_timeout_s)
                key = (ap.name, ap.setpoint_timeout_param, bool(set_here), ap.timeout_action)
                timed.setdefault(key, []).append(str(s))
        text = f"each setpoint checked held up to {checked_s:g} s"
        for (name, param, set_here, action), ids in timed.items():
            text += f"; {name} {', '.join(ids)}: "
            if not param:
                text += "no setpoint timeout (it flies its last command until told otherwise)"
            elif not set_here:
                text += f"{param} as it is (a setpoint held longer than {checked_s:g} s is flown unchecked)"
            elif self.setpoint_timeout_s > checked_s + 1e-9:
                text += (f"{param} {self.setpoint_timeout_s:g} s (a setpoint held longer than {checked_s:g} s is "
                         f"flown unchecked)")
            else:
                text += f"{param} {self.setpoint_timeout_s:g} s, then it {action}"
        return text

    def _start_formation(self, now: float) -> None:
        self._fly_within_envelopes()
        vs = self.telemetry.vehicles
        self.members = [s for s in self.sysids if vs[s].position_m is not None]   # the rest never reported one
        position, _, _ = self.telemetry.arrays(self.members)
        self.topology = formation.initial_topology(self.s, self.o.scheme, position)
        p = self.s.parameters
        self.pending = model.Delay(State(*self.telemetry.arrays(self.members)), p.response_lag_s,
                                   history_s=max(self.o.stale_s, obedience.WINDOW_S))
        aps = [self.autopilots[s] for s in self.members]
        self.obedience = obedience.Obedience(p.envelope, p.k_psi_1_s, p.k_v_1_s, p.dt_s, [ap.hovers for ap in aps],
                                             [ap.timeout_brakes and ap.lost_guided_mode is None for ap in aps])
        self.t0 = now
        self.start_boot_s = {s: vs[s].time_boot_s for s in self.members}
        self.recorder.start(self.s.parameters, self.o.scheme, self.members, self.members, self.o.predict,
                            self.o.stale_s, self.ghost_horizon_s, self.pending)
        flying = [s for s in self.sysids if s not in self.left_out]
        for s in flying:
            self.phase[s] = "formation"
            self.autopilots[s].slow_down_streams()
        self.view.note(self._hold_note())
        self.view.note(f"formation phase: {self.o.scheme.value}, {len(flying)} vehicles"
                       + (f" (left out: {', '.join(map(str, self.left_out))})" if self.left_out else ""))

    def _target(self, t):
        return np.asarray(self.s.target.position_at(t), dtype=float)

    def _title(self, now) -> str:
        t = "-" if self.t0 is None else f"{now - self.t0:.1f}"
        radios = "".join(f" | radio {i}: {r.text()}" for i, r in sorted(self.links.traffic.radios.items()))
        return f"gcs-swarm {self.o.scheme.value} | formation t={t} s | links {len(self.links.conns)}{radios}"

    def _rows(self, now):
        rows, tick = [], self.last_tick
        target = self._target(0.0 if self.t0 is None else now - self.t0)
        for s in self.sysids:
            v, ap = self.telemetry.vehicles[s], self.autopilots.get(s)
            role = nbrs = ""
            if tick is not None and self.phase[s] == "formation":
                k = self.members.index(s)
                role = "stale" if not tick.fresh[k] else ("leader" if tick.leader[k] else "follower")
                nbrs = ";".join(str(self.members[j]) for j in tick.neighbors[k] if j >= 0)
            dist = float(np.linalg.norm(v.position_m - target)) if v.position_m is not None else math.nan
            rows.append(liveview.Row(s, ap.name if ap else "?", ap.mode if ap else "?", v.armed, self.phase[s], role,
                                     nbrs, v.speed_m_s, dist, v.age_s(now),
                                     *self.links.traffic.recent.get(s, (math.nan, math.nan))))
        return rows

    def _seen(self):
        """The swarm the view summarises: (telemetry, the formation's columns)."""
        return self.telemetry, self.members

    def _formation(self, now) -> liveview.Formation | None:
        """The live formation summary, once the formation flies."""
        if self.t0 is None or self.last_tick is None:
            return None
        telemetry, ids = self._seen()
        position, _, _ = telemetry.arrays(ids)
        return liveview.formation(position, self.last_tick.neighbors, self.s, self._target(now - self.t0))

    # --- lifecycle ---
    async def _fly(self) -> None:
        await self._preflight()
        tasks = [asyncio.get_running_loop().create_task(self._launch_or_leave_out(s)) for s in self.autopilots]
        try:
            await asyncio.gather(*tasks)
        finally:
            for t in tasks:                       # one vehicle failed: stop launching the others
                t.cancel()
        await self.arrival

    async def _act_all(self, action: str) -> dict:
        """The action for every vehicle we know, at once; wait (bounded) until their heartbeats confirm."""
        aps = [ap for s, ap in self.autopilots.items() if s not in self.stood_down]
        for ap in aps:
            self.phase[ap.sysid] = "hold"
        results = await asyncio.gather(*(ap.exit_action(action) for ap in aps), return_exceptions=True)
        names = {ap.sysid: {"hold": ap.hold_mode, "rtl": ap.rtl_mode, "land": ap.land_mode}[action] for ap in aps}
        try:
            await self.when(lambda: all(ap.in_mode(names[ap.sysid]) for ap in aps), 5.0, "mode confirmations")
        except MissionError as e:
            log.warning("%s", e)
        summary = {ap.sysid: ap.mode for ap in aps}
        self.view.note(f"{action}: " + ", ".join(f"{s} {m}" for s, m in summary.items()))
        return {"results": [r if isinstance(r, int) else repr(r) for r in results], "modes": summary}

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        o = self.o
        self.clock = Clock(o.time_scale)
        self.ticks = TickSchedule(self.clock, self.sysids, o.rate_hz)
        if o.stats_path:
            self.stats = Stats(self.clock.wall(1.0 / o.rate_hz))
        self.arrival = loop.create_future()
        log_dir = Path(o.log_dir) if o.log_dir else None
        if log_dir:
            log_dir.mkdir(parents=True, exist_ok=True)
        self.links = Links(o.connect, o.sysid, o.compid, log_dir / "flight.tlog" if log_dir else None,
                           signing_key=o.signing_key, require_signed=o.require_signed, pin_sysids=self.sysids,
                           quiet_s=o.stale_s, clock=self.clock.now, open_timeout_s=o.wait_s / o.time_scale)
        origin = self.s.origin
        self.telemetry = Telemetry(self.sysids, LocalFrame(origin.lat_deg, origin.lon_deg, "ardupilot"),
                                   Limits(self.s.parameters.envelope.speed_max_m_s), clock=self.clock.unpaced)
        self.telemetry.on_statustext = self._on_statustext
        self.started_at = self.clock.now()
        self.recorder = recorder.Recorder(self.links.note, o.sysid, o.compid)
        self.commands = Commands(self.links, self.clock)
        self.links.attach(loop, self._on_message)
        pump = loop.create_task(self._pump())
        self.flight_task = loop.create_task(self._fly())
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._abort, "interrupted")
        code, exit_modes = EXIT_OK, None
        try:
            await self.flight_task
            self.view.note(f"arrived at t = {self.t_arrival:.1f} s")
            exit_modes = await self._act_all(o.on_arrival)
        except asyncio.CancelledError:
            code = EXIT_INTERRUPTED if self.reason == "interrupted" else EXIT_FAILED
        except (MissionError, autopilots.RefusedError, LinkError) as e:
            self.reason, code = str(e), EXIT_FAILED
        except FrameError as e:
            self.reason, code = str(e), EXIT_CONFIG
        except Exception as e:
            log.exception("flight failed")
            self.reason, code = f"error: {e!r}", EXIT_FAILED
        if code != EXIT_OK:
            self.view.note(f"stopping ({self.reason}): {o.on_exit} for every vehicle")
            exit_modes = await self._act_all(o.on_exit)
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        pump.cancel()
        now = self.clock.now()
        self.view.update(self._rows(now), self._title(now), force=True, summary=self._formation(now))
        self.view.close()
        flight = self.record.flight(self.t_arrival is not None, self.t_arrival)
        verdict = self.record.verdict(flight, self.s, self.members) if flight is not None else None
        if verdict is not None and verdict.broken and code != EXIT_INTERRUPTED:
            code = EXIT_RULE_BROKEN
        summary = self._write_logs(log_dir, flight, code, exit_modes, verdict)
        if self.stats is not None:
            self.stats.write(o.stats_path)
        self.links.close()
        if summary is not None and log_dir is None:           # with --log it is DIR/metrics.json
            print(json.dumps(summary, indent=2), file=self.view.stream, flush=True)
        print(self._last_line(code, verdict), file=self.view.stream, flush=True)
        return code

    def _last_line(self, code, verdict) -> str:
        """What happened, the exit code, and the rules as the record saw them (the worst figures)."""
        outcome = f"stopped: {self.reason}" if self.reason else f"arrived at t = {self.t_arrival:.1f} s"
        if self.left_out:
            outcome += f"; left out: {', '.join(map(str, self.left_out))}"
        if verdict is None:
            rule = "no formation flown"
        elif verdict.broken:
            rule = "RULES BROKEN: " + "; ".join(verdict.broken)
        else:
            rule = f"rules kept ({verdict.figures})"
        if self.held.late:
            rule += f"; late formation ticks: {self.held.late} (a setpoint held up to {self.held.longest_s:.2f} s)"
        return f"gcs-swarm: exit {code}: {outcome}; {rule}"

    def _per_vehicle(self, refusals) -> dict:
        return {s: refusals.counts.get(s, 0) for s in self.sysids}

    def _traffic(self) -> dict:
        """Bytes per vehicle-second each way over the whole run, and each link's radio as it last reported."""
        t = self.links.traffic
        ages = np.array(self.position_ages_s)
        return {"per_vehicle": t.per_vehicle(self.sysids, self.clock.now() - self.started_at),
                "radios": {i: r.as_dict() for i, r in t.radios.items()},
                "position_age_s": {q: round(float(np.percentile(ages, p)), 3) if len(ages) else None
                                   for q, p in (("p50", 50), ("p90", 90), ("max", 100))}}

    def _write_logs(self, log_dir, flight, code, exit_modes, verdict):
        if flight is None:
            return None
        bridge = {"sysids": self.members, "flavours": {s: ap.name for s, ap in self.autopilots.items()},
                  "formation_start_boot_s": self.start_boot_s, "exit_code": code, "reason": self.reason,
                  "rules_broken": list(verdict.broken), "left_out": self.left_out,
                  "exit": exit_modes, "commands_sent": self.commands.sent, "commands_resent": self.commands.resent,
                  "bad_frames": self.links.bad_frames, "time_scale": self.o.time_scale, "rate_hz": self.o.rate_hz,
                  "envelope": self.s.parameters.envelope.as_dict(),
                  "vehicle_envelopes": {s: e and e.as_dict() for s, e in self.vehicle_envelopes.items()},
                  "implausible_fixes": self._per_vehicle(self.telemetry.implausible),
                  "foreign_source_frames": self._per_vehicle(self.links.sources.foreign),
                  "late_ticks": self.held.late, "setpoint_held_max_s": round(self.held.longest_s, 3),
                  "uncontrolled": {str(s): spans for s, spans in self.uncontrolled.items()},
                  "guided_regained": {str(s): n for s, n in self.regain.count.items()},
                  "obedience": None if self.obedience is None else {
                      "tolerance_m_s": {str(s): round(float(x), 2)
                                        for s, x in zip(self.members, self.obedience.tolerance_m_s)},
                      "worst_error_m_s": {str(s): round(float(e), 2)
                                          for s, e in zip(self.members, self.obedience.worst_m_s)},
                      "least_part_flown": {str(s): None if np.isinf(f) else round(float(f), 2)
                                           for s, f in zip(self.members, self.obedience.least_part)}},
                  "traffic": self._traffic(),
                  "held_still_max_s": {s: round(v, 3) for s, v in self.still.longest_s.items()}}
        if log_dir is None:
            return {**metrics.summary(flight, self.s, self.o.scheme, self.o.seed), "bridge": bridge}
        summary = runlog.write_run(log_dir, flight, self.s, self.o.scheme, self.o.seed, figure=self.o.figure,
                                   replay_html=self.o.figure)
        summary["bridge"] = bridge
        (log_dir / "metrics.json").write_text(json.dumps(summary, indent=2, default=str) + "\n", encoding="utf-8")
        return summary


def fly(o: Options, stream=None) -> int:
    """Run one live flight to its end; the exit code. A link that cannot be opened (a ``tcp:`` peer that never
    listened within --wait) is one line and EXIT_FAILED."""
    try:
        return asyncio.run(Mission(o, stream).run())
    except LinkError as e:
        print(f"gcs-swarm: exit {EXIT_FAILED}: {e}; nothing flown", file=stream or sys.stdout, flush=True)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
