"""PX4 brought back to OFFBOARD (gcs/live/regain.py) and its INT32 parameters read bytewise."""
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import sent_by
from gcs.live.regain import Regain
from gcs.mavlink.autopilots import PX4
from gcs.mavlink.telemetry import LocalFrame, Telemetry, VehicleState


def test_px4_int_parameters_are_read_bytewise():
    tel = Telemetry([1], LocalFrame(-35.363261, 149.165230))
    tel.vehicles[1].autopilot = mavlink.MAV_AUTOPILOT_PX4
    raw = struct.unpack("<f", struct.pack("<i", 5))[0]
    tel.handle(sent_by(mavlink.MAVLink_param_value_message(b"COM_OBL_RC_ACT", raw, mavlink.MAV_PARAM_TYPE_INT32, 9, 2)),
               1.0)
    assert tel.vehicles[1].params == {"COM_OBL_RC_ACT": 5.0}


def test_offboard_lost_for_hold_after_a_gap_in_the_setpoints_is_the_grounds_doing_and_put_back():
    """Regain.lost: a PX4 in AUTO.LOITER whose setpoints had a 0.4 s gap (COM_OF_LOSS_T 0.2 s) within the last
    2 s is put back and counted, and counts for the arrival for 5 s (a deaf one is not waited for); one whose
    setpoints came every 0.1 s (a pilot's Hold), or one in POSCTL after a gap, is not."""
    hold, posctl = PX4.modes["AUTO.LOITER"], PX4.modes["POSCTL"]
    regained = Regain(timeout_s=0.2, retry_s=1.0)

    def px4(sysid, mode, sent_at):
        ap = PX4(sysid, VehicleState(sysid), None, None, None, None)
        ap.state.custom_mode = mode
        ap.setpoints_at.extend(sent_at)
        return ap

    steady = [round(0.1 * k, 1) for k in range(50)]
    late = [t for t in steady if not 3.0 < t < 3.4]
    assert regained.lost(px4(1, hold, late), 4.9) == ("vehicle 1: offboard lost after 0.4 s without a setpoint: "
                                                       "holding, back to OFFBOARD")
    assert regained.lost(px4(2, hold, steady), 4.9) is None
    assert regained.lost(px4(3, posctl, late), 4.9) is None
    later = late + [round(5.0 + 0.1 * k, 1) for k in range(6)]
    assert regained.lost(px4(4, hold, later), 5.6) is None                # that gap ended 2.2 s before: not it
    assert regained.count == {1: 1} and regained.since == {1: (4.9, 5.9)} # asked for OFFBOARD after 1 s of stops
    assert regained.returning(1, 9.8) and not regained.returning(1, 10.0) and not regained.returning(2, 5.0)
    assert regained.back(1) and not regained.back(1)


def test_every_px4_of_the_formation_in_hold_gets_the_stop_setpoint_and_only_the_grounds_drops_a_mode_request():
    """Regain.tick: the stop setpoint to each unguided PX4 in AUTO.LOITER (one the link's losses put there flies
    OFFBOARD again by itself at the first; a pilot's Hold ignores it), none to one in POSCTL; OFFBOARD asked
    only of the one the ground's lateness put out, once its proof of life is streamed, then every retry_s."""
    hold, posctl = PX4.modes["AUTO.LOITER"], PX4.modes["POSCTL"]
    regained, stops, asked = Regain(timeout_s=0.2, retry_s=1.0), [], []
    aps = {}
    for sysid, mode in ((1, hold), (2, hold), (3, posctl)):
        ap = aps[sysid] = PX4(sysid, VehicleState(sysid), None, None, None, None)
        ap.state.custom_mode = mode
        ap.send_wait = lambda alt_m, sysid=sysid: stops.append(sysid)
    regained.since[1] = (4.9, 5.9)
    for now in (5.0, 6.0, 6.5, 7.0):
        regained.tick(now, aps, {1, 2, 3}, 10.0, lambda ap: asked.append((now, ap.sysid)))
    assert sorted(set(stops)) == [1, 2] and len(stops) == 8
    assert asked == [(6.0, 1), (7.0, 1)]
