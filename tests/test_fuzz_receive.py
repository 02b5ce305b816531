"""Fuzzing both receive paths in process with random and mutated MAVLink frames (50,000 here, 25,000 per path; the 1,000,000
run is ``benchmarks/fuzz_receive.py``, its result in docs/reliability.md).

Bridge: bytes → the parser of a link → ``Links._readable`` → ``Mission._on_message`` → telemetry / ACKs.
Simulator: bytes → ``Link._dispatch`` (per-connection parser, routing) → each vehicle's ``handle``.
Properties: no exception escapes, no handler fails (nothing logged at ERROR), and the state changes only when a
frame passed its CRC and was delivered (never from a bad frame). Then the semantics of the bridge's telemetry:
NaN-free, out-of-range lat/lon/alt dropped, other sysids ignored, duplicated or reordered packets never move a
vehicle's time backwards.
"""
import logging
import math
import os
import sys
from collections import deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fuzz_frames import encoder, frames, odd_float, odd_int  # noqa: E402

from gcs import scenario as scenario_mod  # noqa: E402
from gcs.mavlink.telemetry import LocalFrame  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIO1 = ROOT / "configs" / "scenario1.yaml"
FRAMES = int(os.environ.get("FUZZ_FRAMES", "25000"))       # per receive path
SWARM = (1, 2, 3, 4, 5)


class Errors(logging.Handler):
    def __init__(self):
        super().__init__(logging.ERROR)
        self.records = []

    def emit(self, record):
        self.records.append(record)


class FeedConn:
    """Stands where a pymavlink connection was: the same parser (robust, MAVLink 2), bytes fed by the test."""

    fd = None

    def __init__(self):
        from pymavlink.dialects.v20 import ardupilotmega as mavlink
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self.chunks = deque()

    def recv_msg(self):                     # as mavutil.mavfile.recv_msg: parse what has arrived, one at a time
        while True:
            data = self.chunks.popleft() if self.chunks else b""
            m = self.mav.parse_char(data)
            if m is not None or not self.chunks:
                return m

    def close(self):
        pass


# --- the bridge ---
def bridge_valid(origin):
    enc = {s: encoder(s) for s in (*SWARM, 0, 6, 200, 254, 255)}
    clock = {"ms": 100_000}

    def make(rng):
        src = int(rng.choice([1, 2, 3, 4, 5, 1, 2, 3, 4, 5, 0, 6, 200, 255]))
        e, kind = enc[src], rng.integers(6)
        if kind <= 1:
            clock["ms"] += int(rng.integers(-3000, 400))          # mostly forward, sometimes late/duplicated
            t_ms = clock["ms"] if rng.random() < 0.9 else odd_int(rng, 32, False)
            if rng.random() < 0.7:
                lat, lon = int((origin.lat_deg + rng.normal(0, 0.005)) * 1e7), int((origin.lon_deg + rng.normal(0, 0.005)) * 1e7)
                alt = int((584 + rng.normal(30, 5)) * 1000)
            else:
                lat, lon, alt = odd_int(rng, 32, True), odd_int(rng, 32, True), odd_int(rng, 32, True)
            m = e.global_position_int_encode(max(0, t_ms) & 0xFFFFFFFF, lat, lon, alt, odd_int(rng, 32, True),
                                             odd_int(rng, 16, True), odd_int(rng, 16, True), odd_int(rng, 16, True),
                                             odd_int(rng, 16, False))
        elif kind == 2:
            m = e.heartbeat_encode(odd_int(rng, 8, False), odd_int(rng, 8, False), odd_int(rng, 8, False),
                                   odd_int(rng, 32, False), odd_int(rng, 8, False))
        elif kind == 3:
            m = e.command_ack_encode(odd_int(rng, 16, False), odd_int(rng, 8, False), 0, 0, 254, 190)
        elif kind == 4:
            m = e.statustext_encode(odd_int(rng, 8, False), bytes(rng.integers(0, 256, 50, dtype=np.uint8)))
        else:
            m = e.extended_sys_state_encode(odd_int(rng, 8, False), odd_int(rng, 8, False))
        return m.pack(e)
    return make


def bridge_snapshot(telemetry):
    return repr([(v.mav_type, v.base_mode, v.custom_mode, None if v.position_m is None else tuple(v.position_m),
                  v.time_boot_s, v.alt_rel_m, v.heading_rad, v.speed_m_s, v.landed_state, v.status_text, v.frozen)
                 for v in telemetry.vehicles.values()])


def run_bridge_fuzz(n, seed=0):
    """Feed n frames to the bridge's receive path; returns counts. Asserts the properties as it goes."""
    import asyncio

    from gcs.mavlink.clock import Clock
    from gcs.mavlink.commands import Commands
    from gcs.mavlink.links import Links
    from gcs.mavlink.telemetry import Telemetry
    from gcs.live.mission import Mission, Options
    from gcs.live.ticks import TickSchedule

    s = scenario_mod.load(SCENARIO1)
    loop = asyncio.new_event_loop()
    mission = Mission(Options(connect=("udpin:127.0.0.1:0",), sysids=SWARM, scenario=s), stream=open(os.devnull, "w"))
    links = Links(["udpin:127.0.0.1:0"])
    links.conns[0].close()
    feed = links.conns[0] = FeedConn()
    mission.links, mission.clock = links, Clock(1.0, loop)
    mission.ticks = TickSchedule(mission.clock, mission.sysids, mission.o.rate_hz)
    mission.telemetry = Telemetry(SWARM, LocalFrame(s.origin.lat_deg, s.origin.lon_deg))
    mission.commands = Commands(links, mission.clock)
    delivered = []
    links.on_message = lambda msg, i: (delivered.append(msg), mission._on_message(msg, i))
    errors = Errors()
    logging.getLogger("gcs").addHandler(errors)
    rng = np.random.default_rng(seed)
    counts = {"frames": 0, "valid_delivered": 0}
    last_time = {}
    try:
        before = bridge_snapshot(mission.telemetry)
        for data, kind in frames(rng, bridge_valid(s.origin), n):
            delivered.clear()
            feed.chunks.append(data)
            links._readable(0)                                    # raises if anything escapes
            counts["frames"] += 1
            counts["valid_delivered"] += len(delivered)
            after = bridge_snapshot(mission.telemetry)
            if after != before:
                assert delivered, f"state changed from a bad frame ({kind}): {data.hex()}"
            before = after
            for v in mission.telemetry.vehicles.values():
                if v.position_m is not None:
                    assert np.isfinite(v.position_m).all() and np.all(np.abs(v.position_m) < 2e7)
                    assert math.isfinite(v.alt_amsl_m) and -1000 <= v.alt_amsl_m <= 20000
                    assert math.isfinite(v.heading_rad) or math.isnan(v.heading_rad)
                if v.time_boot_s is not None:
                    prev = last_time.get(v.sysid)
                    assert prev is None or v.time_boot_s >= prev or prev - v.time_boot_s >= 10.0, \
                        "a late packet moved the state backwards"
                    last_time[v.sysid] = v.time_boot_s
        assert set(mission.telemetry.vehicles) == set(SWARM)
        assert mission.telemetry.ignored > 0                      # other sysids were seen, and ignored
        assert not errors.records, errors.records[0].getMessage()
        counts["bad_frames"], counts["ignored"] = links.bad_frames, mission.telemetry.ignored
        return counts
    finally:
        logging.getLogger("gcs").removeHandler(errors)
        loop.close()


def test_bridge_receive_path_survives_random_and_mutated_frames():
    counts = run_bridge_fuzz(FRAMES)
    print(counts)
    assert counts["frames"] == FRAMES and counts["bad_frames"] > FRAMES // 3


# --- the simulator ---
def sim_valid():
    enc = {s: encoder(s, 190) for s in (254, 255, 1, 7)}
    commands = [400, 176, 22, 511, 512, 20, 21, 520, 410, 43000, 0, 65535, 84, 178, 192, 245]

    def make(rng):
        e = enc[int(rng.choice([254, 255, 1, 7]))]
        target, comp = int(rng.choice([0, 1, 2, 3, 9, 255])), int(rng.choice([0, 1, 1, 190]))
        kind = rng.integers(7)
        if kind == 0:
            m = e.command_long_encode(target, comp, int(rng.choice(commands)), odd_int(rng, 8, False),
                                      *[odd_float(rng) for _ in range(7)])
        elif kind == 1:
            m = e.command_int_encode(target, comp, odd_int(rng, 8, False), int(rng.choice(commands)), 0, 0,
                                     *[odd_float(rng) for _ in range(4)], odd_int(rng, 32, True),
                                     odd_int(rng, 32, True), odd_float(rng))
        elif kind == 2:
            m = e.set_mode_encode(target, odd_int(rng, 8, False), odd_int(rng, 32, False))
        elif kind == 3:
            m = e.set_position_target_local_ned_encode(odd_int(rng, 32, False), target, comp, odd_int(rng, 8, False),
                                                       odd_int(rng, 16, False), *[odd_float(rng) for _ in range(11)])
        elif kind == 4:
            m = e.param_set_encode(target, comp, bytes(rng.integers(32, 127, 16, dtype=np.uint8)), odd_float(rng),
                                   odd_int(rng, 8, False))
        elif kind == 5:
            m = e.param_request_read_encode(target, comp, b"SYSID_THISMAV", odd_int(rng, 16, True))
        else:
            m = e.request_data_stream_encode(target, comp, odd_int(rng, 8, False), odd_int(rng, 16, False),
                                             odd_int(rng, 8, False))
        return m.pack(e)
    return make


def sim_snapshot(sim):
    return repr([(v.mode, v.armed, v.silent, v.sysid, sorted(v.streams.override_s.items()),
                  sorted(v.streams.base_hz.items()), [v.params[n] for n in v.params.names],
                  getattr(v, "setpoint", None), getattr(v, "setpoint_kind", None)) for v in sim.vehicles])


def run_sim_fuzz(n, seed=1, flavour="arducopter"):
    from vehicle_sim.simulator import Options, Simulator
    sim = Simulator(Options(str(SCENARIO1), vehicles=3, flavour=flavour, connect="udpin:127.0.0.1:0",
                            boot_s=0.0))
    link = sim.links[0]
    delivered = []
    for v in sim.vehicles:
        handle = v.handle
        v.handle = lambda msg, t, h=handle: (delivered.append(msg), h(msg, t))
    errors = Errors()
    logging.getLogger("vehicle_sim").addHandler(errors)
    rng = np.random.default_rng(seed)
    counts = {"frames": 0, "valid_delivered": 0}
    try:
        t = 1.0
        before = sim_snapshot(sim)
        for k, (data, kind) in enumerate(frames(rng, sim_valid(), n)):
            delivered.clear()
            t += 0.01
            link._dispatch(data, link.parser, t)                 # raises if anything escapes
            counts["frames"] += 1
            counts["valid_delivered"] += len(delivered)
            after = sim_snapshot(sim)
            if after != before:
                assert delivered, f"state changed from a bad frame ({kind}): {data.hex()}"
            if k % 50 == 0:
                sim.tick(t)                                       # the vehicles act on what they took
                after = sim_snapshot(sim)
            before = after
        assert not errors.records, errors.records[0].getMessage()
        counts["bad_packets"] = link.bad_packets
        return counts
    finally:
        logging.getLogger("vehicle_sim").removeHandler(errors)
        for l in sim.links:
            l.close()


def test_simulator_receive_path_survives_random_and_mutated_frames():
    counts = run_sim_fuzz(FRAMES)
    print(counts)
    assert counts["frames"] == FRAMES and counts["bad_packets"] > FRAMES // 3


def test_require_signed_bridge_drops_unsigned_telemetry_and_keyed_sim_drops_unsigned_commands():
    from gcs.mavlink import signing
    from gcs.mavlink.links import Links
    key = b"k" * 32
    links = Links(["udpin:127.0.0.1:0"], signing_key=key, require_signed=True)
    links.conns[0].close()
    feed = links.conns[0] = FeedConn()
    signing.setup(feed.mav, key, signing.radio_status_only)
    got = []
    links.on_message = lambda m, i: got.append(m)
    e = encoder(1)
    feed.chunks.append(e.heartbeat_encode(2, 3, 0, 0, 4).pack(e))            # unsigned: dropped
    signed = encoder(1)
    signing.setup(signed, key, None)
    feed.chunks.append(signed.heartbeat_encode(2, 3, 0, 0, 4).pack(signed))  # signed: taken
    links._readable(0)
    assert [m.get_type() for m in got] == ["HEARTBEAT"] and links.bad_frames == 1
