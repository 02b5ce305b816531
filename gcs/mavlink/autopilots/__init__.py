"""Autopilot adapters, one subclass of :class:`base.Autopilot` per flavour, chosen from the HEARTBEAT."""
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .arducopter import ArduCopter
from .arduplane import ArduPlane
from .base import Autopilot, RefusedError
from .px4 import PX4

MULTIROTORS = {mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_TYPE_OCTOROTOR,
               mavlink.MAV_TYPE_TRICOPTER, mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_TYPE_HELICOPTER,
               mavlink.MAV_TYPE_DODECAROTOR, mavlink.MAV_TYPE_DECAROTOR}
FLAVOURS = {cls.name: cls for cls in (ArduCopter, ArduPlane, PX4)}


def from_heartbeat(mav_type: int, autopilot: int):
    """The adapter class for a HEARTBEAT's (type, autopilot), or None if we cannot guide it."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        if mav_type == mavlink.MAV_TYPE_FIXED_WING:
            return ArduPlane
        if mav_type in MULTIROTORS:
            return ArduCopter
    if autopilot == mavlink.MAV_AUTOPILOT_PX4 and mav_type in MULTIROTORS:
        return PX4
    return None


__all__ = ["Autopilot", "ArduCopter", "ArduPlane", "PX4", "FLAVOURS", "RefusedError", "from_heartbeat"]
