"""A small, honest parameter set per flavour, served by the MAVLink parameter protocol; .parm files."""
import math
import re
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

INT_TYPES = {mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_INT32,
             mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_UINT32}
INT8, INT16, INT32 = mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class Spec:
    name: str
    default: float
    type: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf


class Params:
    """Name → value, in a fixed order (PARAM_VALUE index). ``bytewise``: PX4's int encoding in the float."""

    def __init__(self, specs, bytewise: bool = False, overrides=None):
        self.specs = {s.name: s for s in specs}
        self.names = [s.name for s in specs]
        self.values = {s.name: float(s.default) for s in specs}
        self.bytewise = bytewise
        for name, value in (overrides or {}).items():
            if name in self.values:
                self._assign(name, float(value))

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        return name in self.values

    def __len__(self) -> int:
        return len(self.names)

    def encode(self, name: str) -> float:
        """The float that goes in PARAM_VALUE.param_value."""
        value, spec = self.values[name], self.specs[name]
        if self.bytewise and spec.type in INT_TYPES:
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return value

    def decode(self, name: str, raw: float) -> float:
        spec = self.specs[name]
        if self.bytewise and spec.type in INT_TYPES:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)

    def set(self, name: str, raw: float) -> bool:
        """Apply a PARAM_SET; False (and no change) for an unknown name or a non-finite value."""
        return name in self.values and self._assign(name, self.decode(name, raw))

    def _assign(self, name: str, value: float) -> bool:
        """A finite value, rounded for an int type and clamped to the parameter's range."""
        if not math.isfinite(value):
            return False
        spec = self.specs[name]
        if spec.type in INT_TYPES:
            value = float(round(value))
        self.values[name] = min(max(value, spec.minimum), spec.maximum)
        return True


def load_parm(path) -> dict:
    """An ArduPilot .parm file: ``NAME VALUE`` (or ``NAME,VALUE``) a line, ``#`` comments; name → value.
    A line that is neither raises ValueError naming the file and line."""
    values = {}
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            fields = re.split(r"[\s,]+", text)
            try:
                if len(fields) != 2 or not re.fullmatch(r"[A-Z0-9_]{1,16}", fields[0]):
                    raise ValueError
                value = float(fields[1])
                if not math.isfinite(value):
                    raise ValueError
            except ValueError:
                raise ValueError(f"{path}:{number}: expected NAME VALUE, got {line.strip()!r}") from None
            values[fields[0]] = value
    return values
