"""What every autopilot adapter offers the mission, and the MAVLink plumbing they share.

A flavour subclasses :class:`Autopilot` with its mode numbers, its take-off sequence and its guided
setpoint; ``gcs.mavlink.autopilots.from_heartbeat`` picks the subclass. Angles in: ψ in rad CCW from East;
out on the wire: compass (clockwise from North). Every setpoint is made finite and clipped here.
"""
import logging
import math
import struct
from collections import deque
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ...guidance.envelope import Envelope
from ..commands import ACCEPTED, NO_ACK, SUPERSEDED, Command, result_name

log = logging.getLogger(__name__)
VEL_YAW_MASK = 2503                        # SET_POSITION_TARGET_LOCAL_NED: velocity + yaw (0x09C7)
ALT_GAIN_1_S, CLIMB_MAX_M_S = 0.5, 1.5     # altitude hold folded into the vertical velocity
TAKING_OFF_M = 0.5                         # above home and armed: a take-off is under way
POLL_S = 0.1                               # how often a launch re-reads the vehicle's state while it waits
GRAVITY_M_S2 = 9.80665
BOOT_STREAM_HZ = 1.0                       # the slow streams while a vehicle boots and launches
LOSSY_LINK_RETRIES = 8                     # a stream request unanswered while the vehicle answers: asked again
FORMATION_STREAM_HZ = 0.2                  # and once the formation flies: a lost fix still shows within 5 s
SETPOINTS_KEPT_S = 5.0                     # the setpoints sent this long back are kept (their gaps: gcs.live.regain)


class Step(NamedTuple):
    """One launch step: what it is called, the command, and what an ACCEPTED ACK tells of the vehicle's state
    (("armed", True), ("mode", custom_mode), or None: the take-off, whose proof is the climb)."""

    what: str
    command: Command
    effect: tuple | None = None


class RefusedError(RuntimeError):
    """A vehicle kept refusing a step of the lifecycle until its deadline."""


def compass_rad(psi_rad: float) -> float:
    """ψ (CCW from East) → compass yaw in (−π, π] (clockwise from North)."""
    return math.remainder(0.5 * math.pi - psi_rad, 2 * math.pi)


def velocity_yaw(heading_rad: float, speed_m_s: float) -> tuple[float, float, float]:
    """A velocity + yaw setpoint's (vn, ve, yaw) as sent: vn = V sin ψ, ve = V cos ψ, the compass yaw."""
    return speed_m_s * math.sin(heading_rad), speed_m_s * math.cos(heading_rad), compass_rad(heading_rad)


class Autopilot:
    name = "base"
    modes: dict = {}                       # name → custom_mode
    guided_mode = hold_mode = rtl_mode = land_mode = ""
    streams_before_guided = False          # PX4: setpoints must flow before OFFBOARD is accepted
    proof_of_life_s = 0.0                  # this long
    hovers = True                          # waits for the swarm in place (a plane flies the guidance meanwhile)
    setpoint_timeout_param = None          # the vehicle's own timeout on guidance setpoints, if it has one
    # it brakes to a hover at that timeout (the safety filter's backup), with ``timeout_params`` set: the bridge
    # sets it to the hold its filter checks; otherwise only --setpoint-timeout sets it
    timeout_brakes = False
    timeout_params: dict = {}              # int parameters set with the timeout: what it does at it
    timeout_action = "brakes"              # what it does then, as the formation start says it
    lost_guided_mode = None                # the mode its setpoint timeout leaves it in (PX4: out of OFFBOARD)
    int_params_bytewise = False            # PX4: an int parameter's bytes in PARAM_SET's float, typed INT32
    envelope_params: tuple = ()            # what ``envelope`` reads; a tuple of names is one value's names, newest first
    flight_params: tuple = ()              # read with them: what its setpoints and take-off are shaped by
    # at BOOT_STREAM_HZ until the formation flies, then FORMATION_STREAM_HZ: what tells a usable position
    # (telemetry.waiting_for) and the take-off (landed state), and what the flavour reads besides
    slow_streams = (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    unused_streams = ()                    # streamed by default, read by nobody here: stopped (interval −1)
    stops_data_streams = False             # ArduPilot: every REQUEST_DATA_STREAM group stopped first (SRn_* = 0)
    stream_groups = {                      # REQUEST_DATA_STREAM fallback: group → what we need from it
        mavlink.MAV_DATA_STREAM_POSITION: "position",
        mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: "status",
        mavlink.MAV_DATA_STREAM_EXTRA3: "status",
    }

    def __init__(self, sysid, vehicle_state, links, commands, clock, limits, retry_s: float = 1.0):
        self.sysid, self.state, self.links, self.commands, self.clock = sysid, vehicle_state, links, commands, clock
        self.limits = limits                       # guidance.Params: the speed band and turn rate
        self.retry_s = retry_s
        self.assumed = {}                          # "armed" | "mode" → (value, ground time of its ACCEPTED ACK)
        self.setpoints_at = deque()                # ground times of the velocity setpoints sent lately

    # --- modes ---
    def mode_name(self, custom_mode) -> str:
        return next((k for k, v in self.modes.items() if v == custom_mode), str(custom_mode))

    @property
    def mode(self) -> str:
        return "?" if self.state.custom_mode is None else self.mode_name(self.state.custom_mode)

    def in_mode(self, name: str) -> bool:
        return self.state.custom_mode == self.modes.get(name)

    def mode_params(self, name: str) -> tuple:
        return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.modes[name], 0, 0, 0, 0, 0)

    async def set_mode(self, name: str) -> int:
        return await self.commands.send(Command(self.sysid, mavlink.MAV_CMD_DO_SET_MODE, self.mode_params(name)))

    def command(self, command_id: int, *params, as_int=False, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT):
        p = tuple(params) + (0,) * (7 - len(params))
        return Command(self.sysid, command_id, p, as_int, frame)

    async def until_accepted(self, what: str, make, deadline_s: float, on_refusal=None) -> None:
        """Send ``make()`` until ACCEPTED, once per retry_s, naming the vehicle's STATUSTEXT reason."""
        end = self.clock.now() + deadline_s
        while True:
            result = await self.commands.send(make())
            if result == ACCEPTED:
                return
            reason = self.state.status_text
            if on_refusal:
                on_refusal(self.sysid, f"{what}: {result_name(result)} {reason}".rstrip())
            if self.clock.now() >= end:
                raise RefusedError(f"vehicle {self.sysid}: {what} refused ({result_name(result)}): {reason}")
            await self.clock.sleep(self.retry_s)

    async def set_setpoint_timeout(self, value_s: float, deadline_s: float) -> list:
        """Set the vehicle's own timeout on guidance setpoints and ``timeout_params`` (``set_param``); the
        (name, value) set, none when the flavour has no timeout."""
        if self.setpoint_timeout_param is None:
            return []
        await self.set_param(self.setpoint_timeout_param, value_s, deadline_s)
        for name, value in self.timeout_params.items():
            await self.set_param(name, value, deadline_s, as_int=True)
        return [(self.setpoint_timeout_param, value_s), *self.timeout_params.items()]

    async def set_param(self, name: str, value: float, deadline_s: float, as_int: bool = False) -> None:
        """PARAM_SET (REAL32; an int parameter ``as_int`` INT32, bytewise where the flavour says so), resent once
        per retry_s until the vehicle's PARAM_VALUE echoes the value; RefusedError at the deadline."""
        end = self.clock.now() + deadline_s
        kind, raw = mavlink.MAV_PARAM_TYPE_REAL32, value
        if as_int:
            kind = mavlink.MAV_PARAM_TYPE_INT32
            raw = struct.unpack("<f", struct.pack("<i", int(value)))[0] if self.int_params_bytewise else value
        while True:
            self.links.send(self.sysid, self.links.mav.param_set_encode(self.sysid, 1, name.encode(), raw, kind))
            retry_at = min(self.clock.now() + self.retry_s, end)
            while self.clock.now() < retry_at:
                if math.isclose(self.state.params.get(name, math.nan), value, rel_tol=1e-6):
                    return
                await self.clock.sleep(0.05)
            if self.clock.now() >= end:
                raise RefusedError(f"vehicle {self.sysid}: {name} not set to {value:g} "
                                   f"(it reports {self.state.params.get(name, 'nothing')})")

    async def read_params(self, names, deadline_s: float) -> dict:
        """PARAM_REQUEST_READ by name, resent once per retry_s until the vehicle's PARAM_VALUE has answered for
        each (or the deadline: a name the firmware does not have is never answered). → name → value heard."""
        end = self.clock.now() + deadline_s
        while True:
            missing = [n for n in names if n not in self.state.params]
            if not missing or self.clock.now() >= end:
                return {n: self.state.params[n] for n in names if n in self.state.params}
            for n in missing:
                self.links.send(self.sysid, self.links.mav.param_request_read_encode(self.sysid, 1, n.encode(), -1))
            retry_at = min(self.clock.now() + self.retry_s, end)
            while self.clock.now() < retry_at and any(n not in self.state.params for n in missing):
                await self.clock.sleep(0.05)

    async def read_envelope(self, deadline_s: float) -> tuple[Envelope | None, dict]:
        """What the vehicle says it can do, from its own parameters (``envelope_params``): its Envelope, or
        None when it did not answer for all of them in time; and the parameters heard (``flight_params``
        too, kept in ``state.params``)."""
        names = [n for group in self.envelope_params for n in ((group,) if isinstance(group, str) else group)]
        names += self.flight_params
        heard = await self.read_params(names, deadline_s) if names else {}
        return self.envelope_from(heard), heard

    @classmethod
    def envelope_from(cls, params: dict) -> Envelope | None:
        """The Envelope from the parameters heard (name → value; of a tuple of names the first heard counts),
        or None while one of ``envelope_params`` is missing."""
        values = []
        for group in cls.envelope_params:
            value = next((params[n] for n in ((group,) if isinstance(group, str) else group) if n in params), None)
            if value is None:
                return None
            values.append(value)
        return cls.envelope(*values)

    @staticmethod
    def envelope(*values) -> Envelope:
        """The vehicle's Envelope from the values of ``envelope_params``, in their order."""
        raise NotImplementedError

    # --- telemetry ---
    async def request_streams(self, rate_hz: float) -> None:
        """Only what the bridge reads: the firmware's default groups stopped (``stops_data_streams``), then by
        SET_MESSAGE_INTERVAL GLOBAL_POSITION_INT at rate_hz and ``slow_streams`` at BOOT_STREAM_HZ, and
        ``unused_streams`` stopped; REQUEST_DATA_STREAM (whole groups, whole Hz) if the first is refused."""
        if self.stops_data_streams:
            self.links.send(self.sysid, self.links.mav.request_data_stream_encode(
                self.sysid, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0))
        wanted = {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1e6 / rate_hz,
                  **{m: 1e6 / BOOT_STREAM_HZ for m in self.slow_streams}, **{m: -1 for m in self.unused_streams}}
        asks = [self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us) for msg_id, us in wanted.items()]
        results = [await self.commands.send(c) for c in asks]
        if results[0] == ACCEPTED:        # it answers: a request lost both ways is asked again, as long again
            for c, result in zip(asks, results):   # (at 30 % loss each way one of 5 planes lost its EKF stream
                if result == NO_ACK:                # request in about one launch of three, and never flew)
                    await self.commands.send(c, retries=LOSSY_LINK_RETRIES)
            return
        log.info("vehicle %d: SET_MESSAGE_INTERVAL %s, falling back to REQUEST_DATA_STREAM", self.sysid,
                 result_name(results[0]))
        for group, need in self.stream_groups.items():
            hz = rate_hz if need == "position" else BOOT_STREAM_HZ
            msg = self.links.mav.request_data_stream_encode(self.sysid, 1, group, max(1, round(hz)), 1)
            self.links.send(self.sysid, msg)

    def slow_down_streams(self) -> None:
        """Once the formation flies: ``slow_streams`` at FORMATION_STREAM_HZ (tracked, in the background)."""
        for msg_id in self.slow_streams:
            self.commands.fire(self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / FORMATION_STREAM_HZ))

    def position_interval(self, interval_s: float) -> None:
        """GLOBAL_POSITION_INT every interval_s from now on (the radio's back-off; tracked, in the background)."""
        self.commands.fire(self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6 * interval_s))

    # --- lifecycle (a flavour fills launch_step and send_setpoint) ---
    def believed(self) -> tuple[bool, int | None]:
        """(armed, custom_mode) from the newest evidence: the last HEARTBEAT, or an ACCEPTED arm or mode ACK
        that arrived after it (a link keeps the order, so a later heartbeat tells of the later state)."""
        st = self.state
        heard = -math.inf if st.heartbeat_at is None else st.heartbeat_at
        armed, at = self.assumed.get("armed", (st.armed, heard))
        mode, mode_at = self.assumed.get("mode", (st.custom_mode, heard))
        return (armed if at > heard else st.armed), (mode if mode_at > heard else st.custom_mode)

    def launch_step(self, alt_m: float) -> Step | None:
        """What the vehicle needs next on the ground, from ``believed()``; None: nothing to send, it is
        launching by itself."""
        raise NotImplementedError

    def arm_step(self) -> Step:
        return Step("arm", self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), ("armed", True))

    def mode_step(self, name: str) -> Step:
        return Step(f"mode {name}", self.command(mavlink.MAV_CMD_DO_SET_MODE, *self.mode_params(name)),
                    ("mode", self.modes[name]))

    async def launch(self, alt_m: float, deadline_s: float, on_refusal=None) -> None:
        """From the ground into the climb, following the vehicle's state rather than one command's ACK: each
        round sends the step its state calls for (``launch_step``: mode, arm, take-off), so a vehicle that
        disarms (DISARM_DELAY) or leaves the mode goes back to the step it needs, as often as the deadline
        allows. An ACCEPTED arm leads to the take-off at once; the take-off is resent until the vehicle
        climbs, ACK or not, each time after retry_s without a climb (a climbing vehicle may not take a second
        one kindly). Another step whose ACK is lost is resent at once (arm and mode are idempotent), a refused
        one after retry_s. RefusedError at the deadline, naming the last refusal."""
        end, refusal = self.clock.now() + deadline_s, ""
        self.assumed.clear()
        while not self.taking_off():
            if self.clock.now() >= end:
                raise RefusedError(f"vehicle {self.sysid}: not airborne after {deadline_s:.0f} s"
                                   + (f" (last refusal: {refusal})" if refusal else ""))
            step = self.launch_step(alt_m)
            if step is None:
                await self.until(self.taking_off, self.retry_s)
                continue
            result = await self.commands.send(step.command, retries=0)
            if result == ACCEPTED and step.effect is not None:
                self.assumed[step.effect[0]] = (step.effect[1], self.clock.now())
            elif result in (ACCEPTED, NO_ACK) and step.effect is None:   # the take-off: its proof is the climb
                await self.until(self.taking_off, self.retry_s)
            elif result not in (NO_ACK, SUPERSEDED):
                refusal = f"{step.what}: {result_name(result)} {self.state.status_text}".rstrip()
                if on_refusal:
                    on_refusal(self.sysid, refusal)
                await self.until(self.taking_off, self.retry_s)

    async def until(self, condition, timeout_s: float) -> bool:
        """Re-read condition() every POLL_S for at most timeout_s (vehicle time); its last value."""
        end = self.clock.now() + timeout_s
        while not condition() and self.clock.now() < end:
            await self.clock.sleep(min(POLL_S, end - self.clock.now()))
        return condition()

    def taking_off(self) -> bool:
        """Armed (as believed) and off the ground: a take-off under way."""
        st = self.state
        return self.believed()[0] and (st.alt_rel_m > TAKING_OFF_M or st.landed_state in (
            mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_IN_AIR))

    async def stand_down(self) -> None:
        """A vehicle left out of the mission: held in the air (the hold mode), disarmed on the ground, so
        that it cannot launch later on its own; best effort (one tracked command)."""
        if self.taking_off():
            await self.exit_action("hold")
        elif self.believed()[0]:
            await self.commands.send(self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0))

    def flown(self, envelope: Envelope) -> Envelope:
        """The envelope in the guidance's terms (speeds over the ground), once airborne: as the parameters say."""
        return envelope

    def climbed(self, alt_m: float) -> bool:
        return self.state.alt_rel_m >= 0.9 * alt_m

    async def enter_guided(self, deadline_s: float, on_refusal=None) -> None:
        """At altitude: switch to the mode that takes guidance setpoints (no-op if already there)."""
        if not self.in_mode(self.guided_mode):
            await self.until_accepted(f"mode {self.guided_mode}",
                                      lambda: Command(self.sysid, mavlink.MAV_CMD_DO_SET_MODE,
                                                      self.mode_params(self.guided_mode)), deadline_s, on_refusal)

    @property
    def guided(self) -> bool:
        return self.in_mode(self.guided_mode)

    def send_setpoint(self, heading_rad: float, speed_m_s: float, alt_m: float, turn_rate_rad_s: float = 0.0,
                      plan=None) -> None:
        """One tick of guidance: heading ψ (rad) and speed (m/s) at the formation altitude, and how the
        guidance's model flies it from the state it acts on: turn_rate_rad_s, Eq. 14's u_ψ toward it, and plan,
        Eq. 1's (ψ, V) one step on (``formation.Tick``). A multirotor is told the plan's velocity: its velocity
        controller slews straight toward the velocity it is given, so told the setpoint it would cut a chord
        across the arc the safety filter checked; told the plan a step ahead, it flies that arc, its response lag
        behind. The setpoint itself where the plan is missing or not finite. A flavour whose autopilot steers
        otherwise overrides this."""
        if plan is not None and all(math.isfinite(x) for x in plan):
            heading_rad, speed_m_s = plan
        self.send_velocity_yaw(*self.safe(heading_rad, speed_m_s), alt_m)

    def send_wait(self, alt_m: float) -> None:
        """While the rest of the swarm climbs: hover at the formation altitude (a vehicle that ``hovers``)."""
        self.send_velocity_yaw(*self.safe(self.state.heading_rad, 0.0, speed_min_m_s=0.0), alt_m)

    async def exit_action(self, action: str) -> int:
        """hold | rtl | land: the flavour's mode for it."""
        name = {"hold": self.hold_mode, "rtl": self.rtl_mode, "land": self.land_mode}[action]
        return await self.commands.send(Command(self.sysid, mavlink.MAV_CMD_DO_SET_MODE, self.mode_params(name)),
                                        retries=5)

    # --- shared setpoint helpers ---
    def safe(self, heading_rad: float, speed_m_s: float, speed_min_m_s: float | None = None):
        """A finite heading in [0, 2π) and a speed inside the band, whatever came in."""
        lo = self.limits.envelope.speed_min_m_s if speed_min_m_s is None else speed_min_m_s
        if not math.isfinite(heading_rad):
            heading_rad = self.state.heading_rad if math.isfinite(self.state.heading_rad) else 0.0
            log.warning("vehicle %d: non-finite heading replaced by the current one", self.sysid)
        if not math.isfinite(speed_m_s):
            speed_m_s = lo
        return heading_rad % (2 * math.pi), float(min(max(speed_m_s, lo), self.limits.speed_max_m_s))  # np.clip's rule

    def climb_m_s(self, alt_m: float) -> float:
        error = alt_m - self.state.alt_rel_m
        return float(min(max(ALT_GAIN_1_S * error, -CLIMB_MAX_M_S), CLIMB_MAX_M_S)) if math.isfinite(error) else 0.0

    def send_velocity_yaw(self, heading_rad: float, speed_m_s: float, alt_m: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED, mask 2503: ``velocity_yaw``."""
        vn, ve, yaw = velocity_yaw(heading_rad, speed_m_s)
        msg = self.links.mav.set_position_target_local_ned_encode(
            0, self.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, VEL_YAW_MASK, 0.0, 0.0, 0.0, vn, ve,
            -self.climb_m_s(alt_m), 0.0, 0.0, 0.0, yaw, 0.0)
        self.links.send(self.sysid, msg)
        sent, now = self.setpoints_at, self.clock.now()
        sent.append(now)
        while len(sent) > 1 and sent[1] < now - SETPOINTS_KEPT_S:    # the last before a long gap stays
            sent.popleft()
