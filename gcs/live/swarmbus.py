"""The swarm bus: every agent publishes its own vehicle's state and hears everybody else's, over Eclipse Zenoh
(peer to peer; docs/agents.md says why Zenoh and not MAVLink routing).

Identity on the bus is (swarm name, vehicle id): each agent puts on ``gcs-swarm/<swarm>/state/<id>``, and
subscribes to ``gcs-swarm/<swarm>/state/*``; the autopilots' 8-bit sysids do not appear, so every aircraft may
keep sysid 1 and a swarm may exceed 250. Peers on one LAN (one machine included) find each other by Zenoh's
multicast scouting with no flag; ``endpoints`` (``--swarm tcp/10.0.0.1:7447``) joins peers or a router across
networks.

A state is one compact JSON object (``encode``/``decode``); times on the bus are Unix wall seconds (the
companion computers' clocks, GPS- or NTP-disciplined; one machine's clock in tests), so an age survives the
trip. Anything that does not decode into a well-formed state is dropped and counted (``bad``).
Only the newest state per vehicle is kept (``latest``): the guidance needs no history.
"""
import json
import logging
import math
import random
import threading
import time
from typing import NamedTuple

log = logging.getLogger(__name__)
PREFIX = "gcs-swarm"
PHASES = ("wait", "streams", "launch", "climb", "ready", "formation", "hold", "left out")   # gcs.live.mission


class State(NamedTuple):
    """One vehicle's state as its agent publishes it (ENU metres about the scenario origin, SI, ψ CCW from
    East). fix_wall_s: Unix time its position was measured; boot_s: its autopilot's time_boot at that fix."""

    id: int
    phase: str
    fix_wall_s: float
    boot_s: float
    position_m: tuple             # (x, y)
    alt_m: float                  # above home
    heading_rad: float
    speed_m_s: float
    start_wall_s: float | None = None     # the formation start it flies by (Unix s), once started
    start_m: tuple | None = None          # its position at that start (the fixed scheme's graph is built on it)
    start_boot_s: float | None = None     # its autopilot's time_boot at that start
    neighbours: tuple = ()                # vehicle ids it follows this tick
    leader: bool = False
    turn_rate_rad_s: float = 0.0
    arrived: bool = False                 # it judged the swarm arrived
    envelope: tuple | None = None         # its autopilot's (V_min, V_max, turn, a_lat, a_lon), before the formation


def encode(s: State) -> bytes:
    d = {"id": s.id, "ph": s.phase, "t": round(s.fix_wall_s, 4), "b": round(s.boot_s, 3),
         "p": [round(x, 3) for x in s.position_m], "a": round(s.alt_m, 2), "h": round(s.heading_rad, 4), "v": round(s.speed_m_s, 3)}
    if s.start_wall_s is not None:
        d.update(t0=round(s.start_wall_s, 4), p0=[round(x, 3) for x in s.start_m], b0=round(s.start_boot_s, 3),
                 nb=list(s.neighbours), L=int(s.leader), u=round(s.turn_rate_rad_s, 4))
    if s.arrived:
        d["arr"] = 1
    if s.envelope is not None:
        d["env"] = [None if math.isinf(x) else x for x in s.envelope]
    return json.dumps(d, separators=(",", ":")).encode()


def _finite(x) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError("not finite")
    return x


def _pair(x) -> tuple:
    if len(x) != 2:
        raise ValueError("not a pair")
    return (_finite(x[0]), _finite(x[1]))


def decode(payload: bytes, ids) -> State | None:
    """A State from the bus, or None (malformed, a vehicle id not in ``ids``, a non-finite number)."""
    try:
        d = json.loads(payload)
        vid = d["id"]
        if type(vid) is not int or vid not in ids or d["ph"] not in PHASES:
            return None
        started = "t0" in d
        env = d.get("env")
        return State(vid, d["ph"], _finite(d["t"]), _finite(d["b"]), _pair(d["p"]), _finite(d["a"]), _finite(d["h"]),
                     _finite(d["v"]),
                     _finite(d["t0"]) if started else None, _pair(d["p0"]) if started else None,
                     _finite(d["b0"]) if started else None,
                     tuple(int(k) for k in d["nb"] if int(k) in ids) if started else (),
                     bool(d["L"]) if started else False, _finite(d["u"]) if started else 0.0, bool(d.get("arr")),
                     tuple(math.inf if x is None else float(x) for x in env) if env is not None and len(env) == 5
                     else None)
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError):
        return None


def missing() -> str | None:
    """Why the swarm bus cannot open here (Eclipse Zenoh is the ``agents`` extra, not installed), or None."""
    try:
        import zenoh  # noqa: F401
    except ImportError:
        return "the swarm bus needs Eclipse Zenoh, which is not installed: pip install 'gcs-swarm[agents]'"
    return None


def key(swarm: str, vehicle_id="*") -> str:
    return f"{PREFIX}/{swarm}/state/{vehicle_id}"


class Bus:
    """A Zenoh session on the swarm ``swarm``: ``publish(state)``, ``latest`` (id → (State, Unix s heard)).

    loss: the fraction of received states dropped at random (seeded; to test a lossy mesh)."""

    def __init__(self, swarm: str, ids, endpoints=(), loss: float = 0.0, seed: int = 0):
        import zenoh
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"bus loss must lie in [0, 1), got {loss}")
        conf = zenoh.Config()
        if endpoints:
            conf.insert_json5("connect/endpoints", json.dumps(list(endpoints)))
        self.swarm, self.ids = swarm, set(ids)
        self.latest: dict[int, tuple[State, float]] = {}
        self.bad = self.received = self.bytes_in = self.sent = self.bytes_out = 0
        self._loss, self._rng, self._lock = loss, random.Random(seed), threading.Lock()
        self.session = zenoh.open(conf)
        self._publishers = {}
        self._first_sent_wall = None
        self._subscriber = self.session.declare_subscriber(key(swarm), self._on_sample)

    def _on_sample(self, sample) -> None:            # a Zenoh thread
        payload = sample.payload.to_bytes()
        with self._lock:
            if self._loss and self._rng.random() < self._loss:
                return
            self.received += 1
            self.bytes_in += len(payload)
        state = decode(payload, self.ids)
        if state is None or str(sample.key_expr) != key(self.swarm, state.id):
            with self._lock:
                self.bad += 1
            log.debug("swarm bus: dropped a malformed state on %s", sample.key_expr)
            return
        self.latest[state.id] = (state, time.time())

    def publish(self, state: State) -> None:
        pub = self._publishers.get(state.id)
        if pub is None:
            pub = self._publishers[state.id] = self.session.declare_publisher(key(self.swarm, state.id))
        payload = encode(state)
        pub.put(payload)
        self._first_sent_wall = self._first_sent_wall or time.time()
        self.sent += 1
        self.bytes_out += len(payload)

    def stats(self) -> dict:
        """Counts; bytes_out_per_s: the payload published per wall second since the first state (Zenoh's framing
        and the transport's headers not included)."""
        span = time.time() - self._first_sent_wall if self._first_sent_wall else 0.0
        return {"sent": self.sent, "bytes_out": self.bytes_out, "received": self.received, "bytes_in": self.bytes_in,
                "bad": self.bad, "bytes_out_per_s": round(self.bytes_out / span, 1) if span > 0 else None}

    def close(self) -> None:
        try:
            self._subscriber.undeclare()
            for pub in self._publishers.values():
                pub.undeclare()
            self.session.close()
        except Exception as e:                       # closing must not turn an outcome into an error
            log.warning("swarm bus: close failed: %s", e)
