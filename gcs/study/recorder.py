"""The flight recorder: what each formation tick computed from, written into the flight's own tlog, so that
``gcs-swarm replay`` re-runs every tick from exactly it (as ArduPilot's Replay re-runs its EKF from the sensor
data its DataFlash log holds).

The telemetry in a tlog does not fix a tick's inputs: when exactly the tick read its clock, when each position
had arrived (the ages, hence which vehicles counted as fresh and how far the prediction flew them on), the link
delay and clock offset TIMESYNC had measured, whom the tick could command, what it had given the catch-up
(``model.Delay``), and for an agent the states heard over the swarm bus, which its tlog never sees. So, for
every column ``formation.from_telemetry`` runs over, each tick records the fields of its ``VehicleState`` that
the tick reads (position, ψ, V, when the position arrived, its time_boot, the best TIMESYNC reply, frozen,
whether it flies on) and whether it could be commanded; the formation time; what it gave the catch-up; the fixed graph's start
positions whenever they change; and once, at the formation start, the options and parameters flown (JSON).
Inputs, not results: whatever the guidance or its safety filter computes from them, the replay computes again.

Records travel as TUNNEL messages (MAVLink common, id 385, for "arbitrary" data between components) of the
private payload type ``PAYLOAD_TYPE`` (≥ 32768: a local one, as the spec reserves), addressed to the ground
station itself and only ever written to its own tlog (``Links.note``), never sent: MAVProxy, MAVExplorer and
QGroundControl read them as one more standard message. A record fills consecutive messages (128 bytes each),
the first starting with its length and kind; a tick's record precedes the setpoints the tick sends.
"""
import json
import math
import struct
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..guidance import model
from ..guidance.model import State
from ..guidance.swarm import Params
from ..mavlink.telemetry import Telemetry, VehicleState

PAYLOAD_TYPE = 0xB17E             # TUNNEL payload_type of these records (private range: ≥ 32768)
VERSION = 1
CHUNK = 128                       # TUNNEL's payload
HEADER = struct.Struct("<HB")     # a record's length (after the header), its kind
START, GRAPH, TICK = b"S", b"G", b"T"
TICK_HEAD = struct.Struct("<ddB")         # now (vehicle clock s), formation t s, whether the catch-up was given
COLUMN = struct.Struct("<B8d")            # flags; x, y, ψ, V, position_at, time_boot_s, TIMESYNC rtt, offset
GUIDED, FROZEN, POSITION, FLIES_ON = 1, 2, 4, 8   # column flags


class Recorder:
    """Writes the records through ``write(bytes)`` (the tlog only: ``Links.note``), packed by its own MAVLink
    encoder (so the links' sequence numbers skip nothing) as ``sysid``/``compid``."""

    def __init__(self, write, sysid: int, compid: int):
        self.write, self.sysid, self.compid = write, sysid, compid
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.graph = None

    def _record(self, kind: bytes, body: bytes) -> None:
        data = HEADER.pack(len(body), kind[0]) + body
        for k in range(0, len(data), CHUNK):
            part = data[k:k + CHUNK]
            msg = mavlink.MAVLink_tunnel_message(self.sysid, self.compid, PAYLOAD_TYPE, len(part),
                                                 list(part.ljust(CHUNK, b"\0")))
            self.write(msg.pack(self.mav))

    def start(self, params: Params, scheme, columns, sysids, predicted: bool, stale_s: float,
              ghost_horizon_s: float, pending: model.Delay | None = None) -> None:
        """The formation starts: the parameters flown, the scheme, the columns (vehicle ids) and the sysid each
        one's setpoints go to (None: not ours), the options of ``from_telemetry`` and the catch-up's start."""
        first = None if pending is None else {"lag_s": pending.lag_s, "history_s": pending.history_s,
                                              "heading_rad": pending.setpoints[0][0].tolist(),
                                              "speed_m_s": pending.setpoints[0][1].tolist()}
        self.graph = None
        self._record(START, json.dumps({
            "version": VERSION, "parameters": asdict(params), "scheme": scheme.value, "columns": list(columns),
            "sysids": list(sysids), "predicted": predicted, "stale_s": stale_s, "ghost_horizon_s": ghost_horizon_s,
            "pending": first}).encode())

    def tick(self, now: float, t: float, telemetry, columns, guided, topology=None, gave=None) -> None:
        """One formation tick at ``now`` (formation time t): every column's state as the tick read it, whom it
        could command (guided (N,)), the fixed graph's start positions if they changed, and the (ψ, V) it gave
        the catch-up."""
        if topology is not None and (self.graph is None or not np.array_equal(self.graph, topology.start_m)):
            self.graph = np.array(topology.start_m, dtype=float)
            self._record(GRAPH, self.graph.astype("<f8").tobytes())
        parts = [TICK_HEAD.pack(now, t, gave is not None)]
        for column, g in zip(columns, guided):
            v = telemetry.vehicles[column]
            p = (math.nan, math.nan) if v.position_m is None else tuple(map(float, v.position_m))
            rtt, offset = min(v.timesync) if v.timesync else (math.nan, math.nan)
            parts.append(COLUMN.pack(GUIDED * bool(g) | FROZEN * v.frozen | POSITION * (v.position_m is not None)
                                     | FLIES_ON * v.flies_on,
                                     *p, v.heading_rad, v.speed_m_s, _or_nan(v.position_at), _or_nan(v.time_boot_s),
                                     rtt, offset))
        if gave is not None:
            parts.append(np.concatenate([np.asarray(x, dtype="<f8") for x in gave]).tobytes())
        self._record(TICK, b"".join(parts))


def _or_nan(x) -> float:
    return math.nan if x is None else float(x)


def _or_none(x: float):
    return None if math.isnan(x) else x


@dataclass
class Tick:
    """One recorded formation tick."""

    index: int                    # of its last message in the log's messages
    now: float                    # vehicle clock s
    t: float                      # formation time s
    telemetry: Telemetry          # every column's state as the tick read it
    guided: np.ndarray            # (N,) bool
    gave: tuple | None            # (ψ (N,), V (N,)) given to the catch-up
    graph: np.ndarray | None      # the fixed graph's start positions (N, 2) then


@dataclass
class Recording:
    start: dict                   # the START record
    ticks: list

    @property
    def columns(self) -> list:
        return self.start["columns"]

    def parameters(self) -> Params:
        return Params(**self.start["parameters"])

    def pending(self) -> model.Delay | None:
        """The catch-up as it stood at the formation start (None: the tick had none)."""
        p = self.start["pending"]
        if p is None:
            return None
        heading = np.array(p["heading_rad"], dtype=float)
        return model.Delay(State(np.zeros((len(heading), 2)), heading, np.array(p["speed_m_s"], dtype=float)),
                           p["lag_s"], p["history_s"])


class RecordError(ValueError):
    """Records that cannot be read; the message says why."""


def records(messages):
    """(index, kind, body) of each complete record in the messages (TUNNEL of ``PAYLOAD_TYPE``; a record cut
    by the log's end is dropped)."""
    data, need, out = b"", None, []
    for k, m in enumerate(messages):
        if m.get_type() != "TUNNEL" or m.payload_type != PAYLOAD_TYPE:
            continue
        data += bytes(m.payload[:m.payload_length])
        if need is None and len(data) >= HEADER.size:
            need = HEADER.unpack_from(data)[0] + HEADER.size
        if need is not None and len(data) >= need:
            out.append((k, bytes([data[2]]), data[HEADER.size:need]))
            data, need = b"", None
    return out


def read(messages, frame) -> Recording | None:
    """The recording in a log's messages (None: there is none: somebody else's log, or an older bridge's); the
    last formation's, if the log holds several. frame: the scenario's LocalFrame (for the Telemetry)."""
    rec = None
    for index, kind, body in records(messages):
        if kind == START:
            start = json.loads(body)
            if start.get("version") != VERSION:
                raise RecordError(f"tick records of version {start.get('version')}, this replay reads {VERSION}")
            rec, graph = Recording(start, []), None
        elif rec is None:
            continue
        elif kind == GRAPH:
            graph = np.frombuffer(body, dtype="<f8").reshape(-1, 2).copy()
        elif kind == TICK:
            rec.ticks.append(_tick(index, body, rec.columns, frame, graph))
    return rec


def _tick(index: int, body: bytes, columns, frame, graph) -> Tick:
    n = len(columns)
    now, t, given = TICK_HEAD.unpack_from(body)
    telemetry, guided = Telemetry(columns, frame), np.zeros(n, dtype=bool)
    for k, column in enumerate(columns):
        flags, x, y, heading, speed, at, boot, rtt, offset = COLUMN.unpack_from(body, TICK_HEAD.size + k * COLUMN.size)
        telemetry.vehicles[column] = VehicleState(
            column, position_m=np.array((x, y)) if flags & POSITION else None, heading_rad=heading,
            speed_m_s=speed, position_at=_or_none(at), time_boot_s=_or_none(boot), frozen=bool(flags & FROZEN),
            mav_type=mavlink.MAV_TYPE_FIXED_WING if flags & FLIES_ON else None, timesync=deque([] if math.isnan(rtt) else [(rtt, offset)]))
        guided[k] = bool(flags & GUIDED)
    gave = None
    if given:
        g = np.frombuffer(body, dtype="<f8", offset=TICK_HEAD.size + n * COLUMN.size).reshape(2, n)
        gave = (g[0].copy(), g[1].copy())
    return Tick(index, now, t, telemetry, guided, gave, graph)
