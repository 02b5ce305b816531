"""vehicle_sim: N simulated ArduCopter, ArduPlane or PX4 vehicles speaking MAVLink 2, in one process."""
import os

os.environ.setdefault("MAVLINK20", "1")
