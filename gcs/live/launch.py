"""A live flight's launch, vehicle by vehicle: preflight (heartbeats, flavours), streams, the envelope read,
the wait for a usable position (an autopilot powered with the bridge boots for 20-40 s: no GPS fix, then an
EKF not using it), its identity (one source per sysid, a position in the scenario's frame), the departure a
plane waits for (``gcs.guidance.departure``), the take-off, the climb and the guided mode; or, when a vehicle
cannot launch, left out (``Mission``'s docstring says the rule). ``--wait`` bounds everything up to a usable
position, from the bridge's start. A part of ``Mission``, which it is mixed into: it uses the mission's
telemetry, autopilots, clock and view."""
import logging

import numpy as np

from ..guidance import departure
from ..mavlink import autopilots, traffic
from ..scenario import FAR_M

STREAMS_CHECK_S = 1.0             # positions counted this long after a stream request
PARAM_READ_S = 5.0                # a vehicle's envelope parameters not all heard by then: the scenario's is flown
DEPARTURE_MARGIN = 0.2            # of d_safety: a departure path's clearance beyond R̄ (or d_safety)
IDENTITY_S = 2.5                  # a vehicle heard this long (two heartbeats) before it is armed: a second source shows
FAR_JUMPS = 3                     # positions refused this often for lying km away: two aircraft under one sysid
POSITION_POLL_S = 0.2

log = logging.getLogger(__name__)


class MissionError(RuntimeError):
    """The flight cannot go on (a vehicle missing, refusing, lost, or the time limit)."""


class FrameError(RuntimeError):
    """A vehicle lies far outside the scenario: the scenario's frame (its ``origin:``) is wrong; nothing flies."""


class Launch:
    """The launch half of ``Mission``."""

    async def _preflight(self) -> None:
        vs = self.telemetry.vehicles
        self.ready_by = self.clock.now() + self.o.wait_s
        try:
            await self.when(lambda: all(vs[s].heartbeat_at is not None for s in self.sysids), self.o.wait_s,
                            "heartbeats")
        except MissionError:
            missing = [s for s in self.sysids if vs[s].heartbeat_at is None]
            self._leave_out(missing, f"no heartbeat within {self.o.wait_s:.0f} s from sysid(s) "
                                     f"{', '.join(map(str, missing))}")
        for s in self.sysids:
            if s in self.left_out:
                continue
            cls = autopilots.from_heartbeat(vs[s].mav_type, vs[s].autopilot)
            if cls is None:
                raise MissionError(f"vehicle {s}: cannot guide MAV_TYPE {vs[s].mav_type} / "
                                   f"MAV_AUTOPILOT {vs[s].autopilot}")
            self.autopilots[s] = cls(s, vs[s], self.links, self.commands, self.clock, self.s.parameters)
        self.view.note("vehicles: " + ", ".join(f"{s} {ap.name}" for s, ap in self.autopilots.items()))
        self.identified_at = self.clock.now() + IDENTITY_S

    def _leave_out(self, sysids, reason: str) -> None:
        """These vehicles cannot fly this mission: MissionError(reason) if too few are left, else noted."""
        self.left_out.update({s: reason for s in sysids})
        for s in sysids:
            self.phase[s] = "left out"
        can_fly = len(self.sysids) - len(self.left_out)
        if can_fly < self.min_vehicles:
            raise MissionError(f"{reason}; {can_fly} of {len(self.sysids)} vehicles can fly, "
                               f"--min-vehicles {self.min_vehicles}")
        self.view.note(f"left out: {reason}; the formation flies without it ({can_fly} vehicles)")

    async def _set_setpoint_timeout(self, s: int, ap) -> None:
        """The vehicle's own setpoint timeout: the hold the filter checks where it brakes at it (ArduCopter; PX4
        with its offboard loss set to Hold), or --setpoint-timeout where given."""
        if ap.timeout_brakes or self.o.setpoint_timeout_s is not None:
            params = await ap.set_setpoint_timeout(self.setpoint_timeout_s, self.o.arm_timeout_s)
            if params:
                (self.view.note if self.o.setpoint_timeout_s else log.info)(
                    f"vehicle {s}: {params[0][0]} set to {self.setpoint_timeout_s:g} s"
                    + "".join(f", {name} to {value:g}" for name, value in params[1:]))
            else:
                self.view.note(f"vehicle {s}: {ap.name} has no setpoint timeout: --setpoint-timeout not applied")

    async def _launch(self, s: int) -> None:
        ap, v, alt = self.autopilots[s], self.telemetry.vehicles[s], self.s.altitude_m
        self.phase[s] = "streams"
        await self._request_streams(s)
        await self._read_envelope(s, ap)
        self.phase[s] = "position"
        await self._await_position(s)
        if v.armed and ap.climbed(alt):           # a restarted bridge: attach to the airborne vehicle as it is
            self.view.note(f"vehicle {s}: airborne and armed ({ap.mode}): attaching without take-off")
            await self._set_setpoint_timeout(s, ap)
        else:
            await self._check_identity(s)
            await self._set_setpoint_timeout(s, ap)   # one aircraft answers: its own value echoes
            if not ap.hovers:
                self.phase[s] = "departure"
                if not await ap.until(lambda: self._clear_to_depart(s), self.o.arm_timeout_s):
                    raise MissionError(f"vehicle {s}: its departure path not clear after {self.o.arm_timeout_s:.0f} s")
                await self._check_identity(s)
            self.phase[s] = "launch"
            await ap.launch(alt, self.o.arm_timeout_s, self._on_refusal)
        self.phase[s] = "climb"
        await self.when(lambda: ap.climbed(alt), self.o.climb_timeout_s, f"vehicle {s} to climb to {alt:.0f} m")
        if self.vehicle_envelopes.get(s) is not None:
            self.vehicle_envelopes[s] = ap.flown(self.vehicle_envelopes[s])
        if ap.streams_before_guided:
            self.phase[s] = "ready"
            await ap.enter_guided(self.o.arm_timeout_s, self._on_refusal)
        else:
            await ap.enter_guided(self.o.arm_timeout_s, self._on_refusal)
            self.phase[s] = "ready"
        await self.when(lambda: ap.guided, 10.0, f"vehicle {s} to report mode {ap.guided_mode}")

    async def _await_position(self, s: int) -> None:
        """Until the vehicle has a usable position (``VehicleState.waiting_for``), noted each time what it waits
        for changes; MissionError naming what it lacks and its own last refusal once ``--wait`` has run out."""
        v, said = self.telemetry.vehicles[s], None
        while (lacking := v.waiting_for()) is not None:
            if lacking != said:
                self.view.note(f"vehicle {s}: waiting for {lacking}")
                said = lacking
            if self.clock.now() >= self.ready_by:
                raise MissionError(f"vehicle {s}: not ready within --wait {self.o.wait_s:.0f} s: no {lacking}"
                                   + (f" (it says: {v.refusal_text})" if v.refusal_text else ""))
            await self.clock.sleep(POSITION_POLL_S)
        if said is not None:
            self.view.note(f"vehicle {s}: position ready")

    async def _check_identity(self, s: int) -> None:
        """Before a vehicle is armed: one aircraft behind its sysid (``Sources.conflicts``; positions kilometres
        apart under it: MissionError, the rest fly), and in the scenario's frame (FrameError: nothing flies)."""
        await self.clock.sleep_until(self.identified_at)
        v = self.telemetry.vehicles[s]
        two = self.links.sources.conflicts.get(s)
        if two is None and v.far_jumps >= FAR_JUMPS:
            two = f"its positions {v.far_jumps} times kilometres apart, from one source"
        if two is not None:
            raise MissionError(f"vehicle {s}: not armed: sysid {s} is claimed by two sources ({two}); check for two "
                               "aircraft with the same SYSID_THISMAV / MAV_SYS_ID, or fly with --signing-key")
        far_m = float(self.s.beyond_features_m(v.position_m))
        if far_m > FAR_M:
            raise FrameError(f"vehicle {s} is {far_m / 1000:.0f} km outside the scenario (its start, target and "
                             f"obstacles): check the scenario's origin: ({self.s.origin.lat_deg:.6f}, "
                             f"{self.s.origin.lon_deg:.6f}); nothing armed")

    def _grounded(self, s: int) -> bool:
        """A plane held on the ground: not cleared to take off (``_clear_to_depart``) and standing still."""
        ap = self.autopilots.get(s)
        return (ap is not None and not ap.hovers and s not in self.departing
                and not self.telemetry.vehicles[s].speed_m_s > departure.PARKED_M_S)

    def _clear_to_depart(self, s: int) -> bool:
        """Whether plane s may take off now (``departure``; polled, not checked on every message): nothing that
        nobody steers within the larger of R̄ and d_safety, + DEPARTURE_MARGIN · d_safety, of its departure path
        (handed to the guidance, it is then outside the circle a parked plane is avoided as): at its cruise
        speed (AIRSPEED_CRUISE) for the ghost horizon or its take-off (``ArduPlane.takeoff``), the longer, and the
        circle its TAKEOFF flies at the end (``ArduPlane.takeoff_loiter``). If so it is departing from then on:
        along its nose and round that loiter for the others' checks, so that two planes cleared one after the
        other see each other's paths. The first wait is noted."""
        vs, p = self.telemetry.vehicles, self.s.parameters
        seen = [k for k in self.sysids if vs[k].position_m is not None]
        if s not in seen:
            return False
        steered = np.array([self.phase[k] in ("ready", "formation") and not self.autopilots[k].hovers
                            and self.autopilots[k].guided for k in seen])
        nose = np.array([k in self.autopilots and not self.autopilots[k].hovers and not self._grounded(k)
                         for k in seen]) & ~steered
        nose[seen.index(s)] = True
        speed_min, horizon = np.full(len(seen), p.speed_ref_m_s), np.full(len(seen), self.ghost_horizon_s)
        for j in np.flatnonzero(nose):
            cruise, unsteered_s = self.autopilots[seen[j]].takeoff(self.s.altitude_m)
            speed_min[j], horizon[j] = cruise or p.speed_ref_m_s, max(self.ghost_horizon_s, unsteered_s)
        position, heading, speed = self.telemetry.arrays(seen)
        segments = departure.paths(position, heading, speed, nose, speed_min, horizon)
        loiter = self._takeoff_loiter(s)
        loiters = self._takeoff_loiters(seen)
        loiters[0][seen.index(s)], loiters[1][seen.index(s)] = loiter
        clearance = max(p.vehicle_radius_m, p.d_safety_m) + DEPARTURE_MARGIN * p.d_safety_m
        blocked = departure.blockers(seen.index(s), segments, ~steered, clearance, loiters)
        if len(blocked) == 0:
            self.departing.add(s)
            self.loiters[s] = loiter
            return True
        if s not in self.departure_noted:
            self.departure_noted.add(s)
            self.view.note(f"vehicle {s}: waits to take off: " + ", ".join(str(seen[j]) for j in blocked)
                           + " on or near its departure path")
        return False

    def _takeoff_loiter(self, s: int):
        """Where plane s, parked, will circle in its TAKEOFF (``ArduPlane.takeoff_loiter``) if it goes now."""
        v = self.telemetry.vehicles[s]
        return self.autopilots[s].takeoff_loiter(v.position_m, v.heading_rad)

    def _takeoff_loiters(self, ids):
        """The loiters (centres (N, 2), radii (N,)) of the planes among ids cleared to take off and not yet in
        their guided mode, as each was cleared (``departure``: TAKEOFF circles there); NaN for the rest."""
        centre, radius = np.full((len(ids), 2), np.nan), np.full(len(ids), np.nan)
        for j, k in enumerate(ids):
            if k in self.loiters and not self.autopilots[k].guided and self.phase[k] != "formation":
                centre[j], radius[j] = self.loiters[k]
        return centre, radius

    async def _launch_or_leave_out(self, s: int) -> None:
        try:
            await self._launch(s)
        except (MissionError, autopilots.RefusedError) as e:
            self._leave_out([s], str(e))
            self.stood_down.add(s)
            await self.autopilots[s].stand_down()

    async def _request_streams(self, s: int) -> None:
        """Streams requested until positions arrive at half the rate asked or more (a lossy link loses requests
        and ACKs alike; a vehicle's default stream may already be slower), for at most wait_s; then on with a
        slower stream (noted), or MissionError if no GLOBAL_POSITION_INT came at all (one without a fix counts:
        the wait for a usable position is ``_await_position``)."""
        ap, v, rate = self.autopilots[s], self.telemetry.vehicles[s], self.position_rate_hz
        end = max(self.ready_by, self.clock.now() + STREAMS_CHECK_S)
        while True:
            await ap.request_streams(rate)
            before = v.counts.get("GLOBAL_POSITION_INT", 0)
            await self.clock.sleep(STREAMS_CHECK_S)
            hz = (v.counts.get("GLOBAL_POSITION_INT", 0) - before) / STREAMS_CHECK_S
            if hz >= 0.5 * rate:
                return
            if self.clock.now() >= end:
                if not v.counts.get("GLOBAL_POSITION_INT"):
                    raise MissionError(f"vehicle {s}: no GLOBAL_POSITION_INT within --wait {self.o.wait_s:.0f} s")
                self.view.note(f"vehicle {s}: positions at {hz:.1f} Hz, not {rate:g}: flying on")
                return

    def _on_radio(self, msg, link: int) -> None:
        """A RADIO_STATUS from the ground radio of a link: its slowdown (``gcs.mavlink.traffic``) sets the position
        stream of every vehicle of that link in the formation, asked anew when it moved enough; a change is noted."""
        radio = self.links.traffic.radio_status(link, msg, self.clock.now())
        base = 1.0 / self.position_rate_hz
        wanted = traffic.position_interval_s(self.position_rate_hz, radio.slowdown_s)
        moved = [s for s in self.sysids if self.phase[s] == "formation" and self.links.route.get(s) == link
                 and traffic.retune(self.position_interval.get(s, base), wanted, base)]
        for s in moved:
            self.autopilots[s].position_interval(wanted)
            self.position_interval[s] = wanted
        if moved:
            self.view.note(f"radio on link {link}: txbuf {radio.txbuf} %: positions every {wanted:.2f} s "
                           f"(vehicles {', '.join(map(str, moved))})")

    async def _read_envelope(self, s: int, ap) -> None:
        envelope, heard = await ap.read_envelope(PARAM_READ_S)
        self.vehicle_envelopes[s] = envelope
        if envelope is not None:
            self.telemetry.vehicles[s].speed_max_m_s = float(envelope.speed_max_m_s)
        said = ", ".join(f"{k} {v:g}" for k, v in heard.items())
        text = (f"envelope {envelope} ({said})" if envelope is not None else
                f"its envelope parameters were not all heard ({said or 'none'}): the scenario's envelope stands for it")
        # what several vehicles say alike is shown once, for the first of them; the rest go to the log
        (log.info if text in self.envelope_noted else self.view.note)(f"vehicle {s}: {text}")
        self.envelope_noted.add(text)
