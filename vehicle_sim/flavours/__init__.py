"""Autopilot flavours: each one's quirks in one subclass of ``vehicle_sim.vehicle.Vehicle``."""
from .arducopter import ArduCopter
from .arduplane import ArduPlane
from .px4 import PX4

FLAVOURS = {cls.name: cls for cls in (ArduCopter, ArduPlane, PX4)}
