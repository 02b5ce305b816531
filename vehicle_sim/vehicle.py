"""One simulated vehicle's MAVLink side: the services every autopilot offers, and the hooks a flavour fills.

The base class answers HEARTBEAT, the parameter protocol, stream-rate requests, REQUEST_MESSAGE, arming
and mode commands; a flavour (``vehicle_sim.flavours``) subclasses it with its autopilot's numbers, modes
and quirks. Every COMMAND_LONG/COMMAND_INT gets one COMMAND_ACK (UNSUPPORTED for what is not simulated).

Command parameters follow the MAVLink command protocol: NaN in a float parameter (±inf is no value either),
INT32_MAX in COMMAND_INT's x/y, means "unused / use the current value" (MAVSDK sends every parameter it does
not set as NaN). A handler reads its parameters through ``Command`` and names the default of each optional
one; a NaN where the command needs a value is DENIED (``Command.value`` raises ValueError), so no NaN
reaches the vehicle.
"""
import logging
import math
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import telemetry
from .boot import Boot
from .params import Params
from .setpoints import Pose

log = logging.getLogger(__name__)

ACCEPTED, TEMP_REJECTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, \
    mavlink.MAV_RESULT_DENIED
UNSUPPORTED, FAILED = mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_FAILED
FORCE_ARM, FORCE_DISARM = 2989, 21196
INT32_MAX = 2**31 - 1
PREARM_PERIOD_S = 30.0               # ArduPilot repeats its failing pre-arm check while disarmed
CRITICAL, WARNING, INFO = mavlink.MAV_SEVERITY_CRITICAL, mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_INFO


class Command(NamedTuple):
    id: int
    p: tuple             # param1..param7 (for COMMAND_INT, 5 and 6 are x, y as sent, 7 is z)
    frame: int
    is_int: bool
    src_system: int
    src_component: int

    def given(self, k: int) -> bool:
        """Param k (1..7) carries a value: finite (NaN is "unused"; ±inf is no value either), and for
        COMMAND_INT's x/y (5, 6) not INT32_MAX."""
        v = self.p[k - 1]
        return v != INT32_MAX if self.is_int and k in (5, 6) else math.isfinite(v)

    def value(self, k: int, default=None) -> float:
        """Param k, or ``default`` when unused; unused with no default: ValueError (the command is DENIED)."""
        if self.given(k):
            return self.p[k - 1]
        if default is None:
            raise ValueError(f"param{k} is {self.p[k - 1]} but command {self.id} needs a value")
        return default

    def truncated(self, k: int, default=None) -> int:
        """Param k as C's integer cast reads it, toward zero (ArduPilot, PX4's mode fields)."""
        return int(self.value(k, default))

    def rounded(self, k: int, default=None) -> int:
        """Param k as lroundf reads it, halves away from zero (PX4's arm/disarm fields)."""
        v = self.value(k, default)
        return int(math.copysign(math.floor(abs(v) + 0.5), v))


class Home(NamedTuple):
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    north_m: float
    east_m: float
    position_m: tuple


class _LinkWriter:
    """File-like sink for the pymavlink encoder: hands packed bytes to the vehicle's link."""

    def __init__(self, vehicle):
        self.vehicle = vehicle

    def write(self, buf):
        v = self.vehicle
        if not v.silent and v.link is not None:
            v.link.send(buf, v)


class Vehicle:
    # --- what a flavour sets ---
    name = "base"
    mav_type = mavlink.MAV_TYPE_GENERIC
    autopilot = mavlink.MAV_AUTOPILOT_GENERIC
    projection = "ardupilot"
    firmware_version = (0, 0, 0)
    extra_capabilities = 0
    bytewise_params = False
    sysid_param = "SYSID_THISMAV"
    modes: dict = {}                     # name → custom_mode
    boot_mode = ""
    default_stream_hz: dict = {}
    stream_groups: dict = {}
    set_mode_ack_command = mavlink.MAVLINK_MSG_ID_SET_MODE
    boot_timeline = None                 # vehicle_sim.boot.Timeline: how the firmware boots
    announces_home = False               # HOME_POSITION sent by itself once home is set (ArduPilot)
    auto_disarm_param = None             # seconds on the ground armed without taking off
    arm_failed_result = FAILED
    unused_interval_us = None            # SET_MESSAGE_INTERVAL with param2 NaN: None = DENIED
    rtl_mode = land_mode = None
    loop_class = None                    # the inner loop (``vehicle_sim.inner_loops``) of the firmware
    loop_params: tuple = ()              # the parameters only that inner loop reads (``loop_settings``)

    def __init__(self, index, sysid, swarm, sensors, origin, boot: Boot, param_specs, params_overrides=None):
        self.i, self.swarm, self.sensors, self.origin = index, swarm, sensors, origin
        self.params = Params(param_specs, self.bytewise_params,
                             {**(params_overrides or {}), self.sysid_param: sysid})
        self.link = None
        self.mav = mavlink.MAVLink(_LinkWriter(self), srcSystem=sysid, srcComponent=1)
        self.boot = boot
        self.home_sent = False
        self.streams = telemetry.Streams(self.default_stream_hz, self.stream_groups)
        self.mode = self.modes[self.boot_mode] if self.modes else 0
        self.armed = False
        self.armed_at_s = self.grounded_since_s = 0.0
        self.first_armed_s = None
        self.failsafe = False
        self.silent = False
        self.deaf = False                    # hears nothing (--deaf), reports on
        self.pilot = None                    # (ENU course rad, speed m/s, altitude m) a pilot flies (--pilot)
        self.frozen = None                   # Kinematics held since the freeze
        self.last_gcs_heartbeat_s = None
        self.next_heartbeat_s = 0.0
        self.next_prearm_text_s = PREARM_PERIOD_S     # AP_Arming reports its first failing check 30 s after boot
        self.was_airborne = False
        self.home = self._home_here()
        self.configure_loop()

    # --- identity and state ---
    @property
    def sysid(self) -> int:
        return int(self.params[self.sysid_param])

    @property
    def airborne(self) -> bool:
        return bool(self.swarm.airborne[self.i])

    @property
    def mode_name(self) -> str:
        return next((k for k, v in self.modes.items() if v == self.mode), str(self.mode))

    def position_ok(self, t_s: float) -> bool:
        """The EKF has an absolute position (modes that need one may be entered)."""
        return self.boot.position_ok(t_s)

    def prearm_text(self, refusal: str) -> str:
        """The periodic pre-arm report of an arming refusal (ArduPilot: "Arm: X" → "PreArm: X")."""
        return refusal

    def landed_state(self) -> int:
        if not self.airborne:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        climb = float(self.swarm.climb_m_s[self.i])
        return (mavlink.MAV_LANDED_STATE_TAKEOFF if climb > 0.3 else
                mavlink.MAV_LANDED_STATE_LANDING if climb < -0.3 else mavlink.MAV_LANDED_STATE_IN_AIR)

    def kinematics(self, t_s):
        return self.frozen if self.frozen is not None else self.sensors.kinematics(self.i)

    def pose(self) -> Pose:
        s, i = self.swarm, self.i
        return Pose(tuple(s.position_m[i]), tuple(self.sensors.ekf_origin_m[i]), float(s.alt_m[i]),
                    0.5 * math.pi - float(s.heading_rad[i]), self.home.alt_amsl_m)

    def _home_here(self) -> Home:
        p = self.swarm.position_m[self.i]
        lat, lon = self.sensors.latlon(p)
        local = p - self.sensors.ekf_origin_m[self.i]
        return Home(float(lat), float(lon), self.origin.alt_m + float(self.swarm.alt_m[self.i]),
                    float(local[1]), float(local[0]), (float(p[0]), float(p[1])))

    # --- flavour hooks ---
    @classmethod
    def make_param_specs(cls) -> tuple:
        return ()

    @classmethod
    def paper_param_specs(cls, specs, scenario_params) -> tuple:
        """``--dynamics paper``: the paper's vehicle has no inner loop for parameters to describe, so those of
        the firmware's are left out; a ground station that asks for them learns nothing and flies the
        scenario's envelope (which the vehicle flies)."""
        return tuple(s for s in specs if s.name not in cls.loop_params)

    @staticmethod
    def loop_settings(params) -> dict:
        """The inner loop's settings from the firmware's parameters (``loop_class.configure``)."""
        return {}

    def configure_loop(self):
        """Boot values and every PARAM_SET reach the inner loop (the paper's vehicle has none to reach)."""
        if self.swarm.loop.reads_params:
            self.swarm.loop.configure(self.i, **self.loop_settings(self.params))

    def base_mode(self) -> int:
        return mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def system_status(self) -> int:
        if self.failsafe:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def set_mode(self, custom_mode: int, t_s: float) -> int:
        name = next((k for k, v in self.modes.items() if v == custom_mode), None)
        enter = getattr(self, "enter_" + name.lower().replace(".", "_"), None) if name else None
        if enter is None:
            return FAILED
        result = enter(t_s)
        if result == ACCEPTED:
            self.mode = custom_mode
        return result

    def mode_from_do_set_mode(self, c: Command):
        return c.truncated(2) if c.truncated(1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None

    def mode_allows_arming(self) -> bool:
        return True

    def gcs_failsafe_action(self, t_s):
        """Called once when the GCS heartbeat is lost (and the failsafe is enabled)."""

    def gcs_failsafe_settings(self):
        """(enabled, timeout_s, gcs_sysid or None for any GCS)."""
        return False, math.inf, None

    def on_armed(self, t_s):
        pass

    def update_flavour(self, t_s):
        pass

    def on_setpoint(self, msg, t_s):
        pass

    def on_request_data_stream(self, msg, t_s):
        pass

    # --- per tick ---
    def update(self, t_s: float) -> None:
        for text in self.boot.texts_due(t_s):
            self.statustext(text)
        refusals = self.boot.refusals(t_s)
        if not self.armed and refusals and self.boot.streams(t_s) and t_s >= self.next_prearm_text_s:
            self.statustext(self.prearm_text(refusals[0]), CRITICAL)
            self.next_prearm_text_s = t_s + PREARM_PERIOD_S
        if not self.home_sent and self.announces_home and self.boot.home(t_s):
            self.home_sent = self.send_message(telemetry.HOME_POSITION, t_s)
        airborne = self.airborne
        if self.was_airborne and not airborne:
            self.grounded_since_s = t_s
            self.on_touchdown(t_s)
        self.was_airborne = airborne
        if self.armed and not airborne and self.auto_disarm_param and self._auto_disarm_due(t_s):
            self.disarm(t_s, "Auto disarmed")
        enabled, timeout_s, _ = self.gcs_failsafe_settings()
        lost = (self.last_gcs_heartbeat_s is not None and t_s - self.last_gcs_heartbeat_s > timeout_s)
        if enabled and lost and not self.failsafe and self.armed and airborne:
            self.failsafe = True
            self.statustext("GCS Failsafe On", CRITICAL)
            self.gcs_failsafe_action(t_s)
        elif self.failsafe and not lost:
            self.failsafe = False
            self.statustext("GCS Failsafe Cleared", INFO)
        self.update_flavour(t_s)

    def _auto_disarm_due(self, t_s) -> bool:
        delay_s = self.params[self.auto_disarm_param]
        return delay_s > 0 and t_s - max(self.armed_at_s, self.grounded_since_s) > delay_s

    def on_touchdown(self, t_s):
        if self.armed and self.mode in (self.modes.get(self.land_mode), self.modes.get(self.rtl_mode)):
            self.disarm(t_s, "Disarming: landed")

    def send_due(self, t_s: float) -> None:
        if self.silent:
            return
        if t_s >= self.next_heartbeat_s:
            self.next_heartbeat_s = max(self.next_heartbeat_s + 1.0, t_s)
            self.mav.heartbeat_send(self.mav_type, self.autopilot, self.base_mode(), self.mode,
                                    self.system_status())
        if not self.boot.streams(t_s):
            return
        for msg_id in self.streams.due(t_s):
            self.send_message(msg_id, t_s)

    def send_message(self, msg_id: int, t_s: float) -> bool:
        msg = telemetry.build(self, msg_id, t_s, self.kinematics(t_s))
        if msg is not None:
            self.mav.send(msg)
        return msg is not None

    def statustext(self, text: str, severity=INFO):
        log.info("vehicle %d: %s", self.sysid, text)
        self.mav.statustext_send(severity, text.encode()[:50])

    # --- incoming ---
    def handle(self, msg, t_s: float) -> None:
        if self.silent or self.deaf:
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid) or getattr(msg, "target_component", 0) not in (0, 1):
            return
        handler = getattr(self, "on_" + msg.get_type().lower(), None)
        if handler is not None:
            handler(msg, t_s)

    def on_heartbeat(self, msg, t_s):
        _, _, gcs_sysid = self.gcs_failsafe_settings()
        if msg.type == mavlink.MAV_TYPE_GCS and gcs_sysid in (None, msg.get_srcSystem()):
            self.last_gcs_heartbeat_s = t_s

    def on_timesync(self, msg, t_s):
        """As ArduPilot and PX4: a request (tc1 = 0) is answered with our time (ns since boot) and its ts1."""
        if msg.tc1 == 0:
            self.mav.timesync_send(int(t_s * 1e9), msg.ts1)

    def on_set_position_target_local_ned(self, msg, t_s):
        self.on_setpoint(msg, t_s)

    on_set_position_target_global_int = on_set_position_target_local_ned

    def on_command_long(self, msg, t_s):
        self._command(Command(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                            msg.param6, msg.param7), 0, False, msg.get_srcSystem(),
                              msg.get_srcComponent()), t_s)

    def on_command_int(self, msg, t_s):
        self._command(Command(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z),
                              msg.frame, True, msg.get_srcSystem(), msg.get_srcComponent()), t_s)

    def _command(self, c: Command, t_s):
        handler = getattr(self, self.COMMANDS.get(c.id, "cmd_unsupported"))
        try:
            result = handler(c, t_s)
        except (ValueError, OverflowError) as e:       # NaN or absurd parameters
            log.warning("vehicle %d: command %d rejected: %s", self.sysid, c.id, e)
            result = DENIED
        self.mav.command_ack_send(c.id, result, 0, 0, c.src_system, c.src_component)

    def on_set_mode(self, msg, t_s):
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = self.set_mode(msg.custom_mode, t_s)
        else:
            result = FAILED
        self.mav.command_ack_send(self.set_mode_ack_command, result, 0, 0, msg.get_srcSystem(),
                                  msg.get_srcComponent())

    def on_param_request_list(self, msg, t_s):
        for name in self.params.names:
            self._param_value(name)

    def on_param_request_read(self, msg, t_s):
        name = msg.param_id if msg.param_index < 0 else (
            self.params.names[msg.param_index] if msg.param_index < len(self.params) else None)
        if name in self.params:
            self._param_value(name)

    def on_param_set(self, msg, t_s):
        if self.params.set(msg.param_id, msg.param_value):
            self.configure_loop()
            self.mav.srcSystem = self.sysid
            if self.link is not None:
                self.link.sysids_changed()
            self._param_value(msg.param_id)

    def _param_value(self, name):
        self.mav.param_value_send(name.encode(), self.params.encode(name), self.params.specs[name].type,
                                  len(self.params), self.params.names.index(name))

    def on_mission_request_list(self, msg, t_s):
        self.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type)

    # --- commands every flavour shares ---
    COMMANDS = {
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "cmd_arm_disarm",
        mavlink.MAV_CMD_DO_SET_MODE: "cmd_do_set_mode",
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: "cmd_set_message_interval",
        mavlink.MAV_CMD_REQUEST_MESSAGE: "cmd_request_message",
        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: "cmd_request_autopilot_capabilities",
        mavlink.MAV_CMD_GET_HOME_POSITION: "cmd_get_home_position",
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "cmd_rtl",
        mavlink.MAV_CMD_NAV_LAND: "cmd_land",
    }

    def cmd_unsupported(self, c, t_s):
        return UNSUPPORTED

    def cmd_do_set_mode(self, c, t_s):
        custom = self.mode_from_do_set_mode(c)
        return FAILED if custom is None else self.set_mode(custom, t_s)

    def cmd_rtl(self, c, t_s):
        return self.set_mode(self.modes[self.rtl_mode], t_s) if self.rtl_mode else UNSUPPORTED

    def cmd_land(self, c, t_s):
        return self.set_mode(self.modes[self.land_mode], t_s) if self.land_mode else UNSUPPORTED

    def cmd_set_message_interval(self, c, t_s):
        msg_id = c.truncated(1)
        if msg_id not in telemetry.SENDABLE or msg_id in (telemetry.HOME_POSITION, telemetry.AUTOPILOT_VERSION):
            return DENIED
        self.streams.set_interval(msg_id, c.value(2, self.unused_interval_us), t_s)
        return ACCEPTED

    def cmd_request_message(self, c, t_s):
        msg_id = c.truncated(1)
        if msg_id not in telemetry.SENDABLE:
            return DENIED
        self.send_message(msg_id, t_s)
        return ACCEPTED

    def cmd_request_autopilot_capabilities(self, c, t_s):
        self.send_message(telemetry.AUTOPILOT_VERSION, t_s)
        return ACCEPTED

    def cmd_get_home_position(self, c, t_s):
        return ACCEPTED if self.send_message(telemetry.HOME_POSITION, t_s) else FAILED

    def arm_request(self, c: Command):
        """COMPONENT_ARM_DISARM → (1 arm, 0 disarm, None neither: UNSUPPORTED; forced), as the firmware reads it."""
        raise NotImplementedError

    def cmd_arm_disarm(self, c, t_s):
        action, force = self.arm_request(c)
        if action == 1:
            return self.arm(t_s, force)
        if action == 0:
            if self.armed and self.airborne and not force:
                self.statustext(self.disarm_refused_text, CRITICAL)
                return self.arm_failed_result
            self.disarm(t_s, "Disarming motors")
            return ACCEPTED
        return UNSUPPORTED

    disarm_refused_text = "Disarm: vehicle is flying"
    mode_not_armable_text = "Arm: Mode not armable"

    def arm(self, t_s, force=False) -> int:
        if self.armed:
            return ACCEPTED
        if not force:
            refusals = self.boot.refusals(t_s)
            for text in refusals:
                self.statustext(text, CRITICAL)
            if refusals:
                return self.arm_failed_result
            if not self.mode_allows_arming():
                self.statustext(self.mode_not_armable_text, CRITICAL)
                return self.arm_failed_result
        self.armed, self.armed_at_s = True, t_s
        if self.first_armed_s is None:
            self.first_armed_s = t_s
        if not self.airborne:
            self.home = self._home_here()
        self.statustext("Arming motors")
        self.on_armed(t_s)
        return ACCEPTED

    def disarm(self, t_s, reason: str):
        if self.armed:
            self.armed = False
            self.statustext(reason)
            if self.airborne:                  # forced disarm in the air: it falls
                self.swarm.climb_at(self.i, -self.swarm.airframe.sink_max_m_s)

    # --- faults ---
    def pilot_takes_over(self, heading_deg=None, speed_m_s=None):
        """A pilot flies the compass heading and speed given (None: the velocity it has now) at its altitude."""
        s, i = self.swarm, self.i
        course = float(s.heading_rad[i]) if heading_deg is None else 0.5 * math.pi - math.radians(heading_deg)
        self.pilot = (course, float(s.speed_m_s[i]) if speed_m_s is None else speed_m_s, float(s.alt_m[i]))

    def pilot_command(self) -> tuple:
        """What the pilot flies: (compass heading deg, speed m/s, altitude m)."""
        course, speed, alt = self.pilot
        return math.degrees(0.5 * math.pi - course) % 360.0, speed, alt

    def fly_pilot(self):
        course, speed, alt = self.pilot
        self.swarm.fly_velocity(self.i, course, speed)
        self.swarm.hold_altitude(self.i, alt)

    def pilot_hands_back(self, t_s):
        """The pilot hands back: the vehicle re-enters its mode (GUIDED: hover or loiter until told more), as
        a switch back to it does; where that is refused, it stops."""
        self.pilot = None
        if self.set_mode(self.mode, t_s) != ACCEPTED:
            self.swarm.stop(self.i)

    def freeze(self, t_s):
        self.frozen = self.sensors.kinematics(self.i)
