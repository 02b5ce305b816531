"""Random and mutated MAVLink frames for fuzzing the receive paths of the bridge and of the simulator, in process.

``frames(rng, make_valid, n)`` yields (bytes, kind): kind "valid" (a well-formed frame from make_valid),
"random" (random bytes), or "mutated" (a valid frame with bytes flipped, cut, doubled or spliced). A mutated
frame that still passes its CRC is a valid frame with odd contents (about 1 in 65,536): the checks below
count those as valid, by what the parser made of them, not by how they were made.
"""
import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

ODD_FLOATS = (math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, -0.0, 1e-45)


def odd_float(rng):
    return float(ODD_FLOATS[rng.integers(len(ODD_FLOATS))]) if rng.random() < 0.3 else float(rng.normal(0, 1e3))


def odd_int(rng, bits, signed):
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    pick = rng.random()
    if pick < 0.2:
        return lo
    if pick < 0.4:
        return hi
    return int(rng.integers(lo, hi, endpoint=True))


def mutate(rng, frame: bytes, other: bytes) -> bytes:
    b = bytearray(frame)
    op = rng.integers(5)
    if op == 0:                                             # flip 1..4 bytes
        for _ in range(rng.integers(1, 5)):
            b[rng.integers(len(b))] = rng.integers(256)
    elif op == 1:                                           # truncate
        b = b[:rng.integers(len(b))]
    elif op == 2:                                           # length byte lies
        b[1] = rng.integers(256)
    elif op == 3:                                           # two frames spliced
        cut = rng.integers(len(b))
        b = b[:cut] + bytearray(other[rng.integers(len(other)):])
    else:                                                   # doubled with a flipped byte in the copy
        copy = bytearray(b)
        copy[rng.integers(len(copy))] ^= 1 + rng.integers(255)
        b = b + copy
    return bytes(b)


def frames(rng, make_valid, n: int):
    last = make_valid(rng)
    for _ in range(n):
        pick = rng.random()
        if pick < 0.3:
            last = make_valid(rng)
            yield last, "valid"
        elif pick < 0.5:
            yield bytes(rng.integers(0, 256, rng.integers(1, 300), dtype=np.uint8)), "random"
        else:
            yield mutate(rng, make_valid(rng), last), "mutated"


def encoder(sysid, compid=1):
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
