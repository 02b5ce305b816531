"""Telemetry the bridge can trust without a key (no signing anywhere): a hostile peer forges GLOBAL_POSITION_INT
for every vehicle at ~300 datagrams/s, 700–1,100 m from where each really is, during a whole flight, while a
real GPS glitch (vehicle_sim --gps-glitch) throws one vehicle's reported position 200 m. The forger sits on the
path, as a router would (``SpoofingRelay``), so it knows every vehicle's latest position and clock and stamps its
forgeries just after them. Two flights: forgeries from another address than the vehicles' (source pinning drops
them) and from the vehicles' own address (the plausibility gate alone refuses them). Judged from vehicle_sim's
ground truth: the mission completes safely, the bridge's view never jumps and never leaves the truth, and the
counters in metrics.json say what was refused."""
import math
import select
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import assert_safe_and_complete, free_port, fly_faulted, read_truth

VEHICLES = 5
GLITCHED = 3
RATE = 300                     # forged datagrams per second
METRES_PER_DEG = 111_320.0


class SpoofingRelay:
    """Forwards vehicle_sim ↔ bridge datagrams, learning each vehicle's last GLOBAL_POSITION_INT, and forges
    one for each vehicle in turn at ``rate``/s while the watched bridge runs: 700–1,100 m from the last real
    one in a random direction, 1–90 ms after it, with its altitude and velocity. ``foreign``: the forgeries,
    with forged autopilot heartbeats among them, leave from another socket than the relayed traffic."""

    def __init__(self, bridge_port, foreign, rate=RATE, seed=0):
        def udp():
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            return s
        self.sim_side, self.bridge_side = udp(), udp()
        self.forge_side = udp() if foreign else self.bridge_side
        self.foreign, self.rate, self.rng = foreign, rate, np.random.default_rng(seed)
        self.bridge, self.sim, self.bridge_proc = ("127.0.0.1", bridge_port), None, None
        self.parser = mavlink.MAVLink(None)
        self.last = {}                                  # sysid → its last real GLOBAL_POSITION_INT
        self.forgers = {}
        self.sent = {"positions": 0, "heartbeats": 0}
        self.forged_at, self.bridge_heard_at = [], 0.0  # when each forgery left; the bridge last spoke
        self.answered = 0                               # datagrams the bridge sent to the forger's socket
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    @property
    def sim_port(self):
        return self.sim_side.getsockname()[1]

    def watch(self, bridge):
        self.bridge_proc = bridge
        return bridge

    @property
    def sent_while_bridge_spoke(self) -> int:
        """Forgeries sent before the bridge's last datagram (the ones after may find its socket closed)."""
        return int(np.searchsorted(self.forged_at, self.bridge_heard_at, side="right"))

    def close(self):
        self.stop.set()
        self.thread.join(5)
        for s in {self.sim_side, self.bridge_side, self.forge_side}:
            s.close()

    def _run(self):
        socks, due, k = list({self.sim_side, self.bridge_side, self.forge_side}), time.monotonic(), 0
        while not self.stop.is_set():
            forging = bool(self.last) and self.bridge_proc is not None and self.bridge_proc.poll() is None
            ready, _, _ = select.select(socks, [], [], max(0.0, due - time.monotonic()) if forging else 0.05)
            for sock in ready:
                self._drain(sock)
            if forging and time.monotonic() >= due:
                self._forge(k)
                k += 1
                due = max(due + 1.0 / self.rate, time.monotonic() - 1.0)

    def _drain(self, sock):
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError):
                return
            if self.foreign and sock is self.forge_side:
                self.answered += 1
            elif sock is self.sim_side:
                self.sim = addr
                if data[:1] == b"\xfd" and data[7:10] == b"\x21\x00\x00":          # GLOBAL_POSITION_INT (33)
                    for m in self.parser.parse_buffer(data) or []:
                        self.last[m.get_srcSystem()] = m
                self.bridge_side.sendto(data, self.bridge)
            else:
                self.bridge_heard_at = time.monotonic()
                if self.sim is not None:
                    self.sim_side.sendto(data, self.sim)

    def _forge(self, k):
        sysids = sorted(self.last)
        sysid = sysids[k % len(sysids)]
        mav = self.forgers.setdefault(sysid, mavlink.MAVLink(None, sysid, 1))
        if self.foreign and k % 5 == 0:                 # an armed copter in LAND, to win the pin or the mode
            msg = mav.heartbeat_encode(2, 3, 217, 9, 4)
            self.sent["heartbeats"] += 1
        else:
            m = self.last[sysid]
            d, bearing = self.rng.uniform(700.0, 1100.0), self.rng.uniform(0.0, 2 * math.pi)
            lat = m.lat + int(d * math.sin(bearing) / METRES_PER_DEG * 1e7)
            lon = m.lon + int(d * math.cos(bearing) / (METRES_PER_DEG * math.cos(math.radians(m.lat * 1e-7))) * 1e7)
            msg = mav.global_position_int_encode(m.time_boot_ms + int(self.rng.integers(1, 90)), lat, lon, m.alt,
                                                 m.relative_alt, m.vx, m.vy, m.vz, m.hdg)
            self.sent["positions"] += 1
        self.forge_side.sendto(msg.pack(mav), self.bridge)
        self.forged_at.append(time.monotonic())


def fly_spoofed(procs, tmp_path, foreign):
    port = free_port()
    relay = SpoofingRelay(port, foreign)
    try:
        r = fly_faulted(procs, tmp_path, vehicles=VEHICLES, sim_extra=["--gps-glitch", f"{GLITCHED}@40"],
                        sim_link=["--connect", f"udpout:127.0.0.1:{relay.sim_port}"],
                        bridge_url=f"udpin:127.0.0.1:{port}", during=lambda sim, bridge, url, start: relay.watch(bridge))
    finally:
        relay.close()
    return r, relay


def view_against_truth(r):
    """From the bridge's trajectory.csv: (the largest step of any vehicle between two ticks, the largest step
    beyond what V_max flies in the time between them (a starved bridge ticks seconds apart), the largest
    distance at a tick between where the bridge saw a vehicle and where it truly was)."""
    data = np.genfromtxt(r["run"] / "trajectory.csv", delimiter=",", skip_header=1, usecols=(0, 1, 2, 3))
    n = int(data[:, 1].max())
    data = data[:len(data) // n * n].reshape(-1, n, 4)
    ticks, view = data[:, 0, 0], data[:, :, 2:4]
    step = np.linalg.norm(np.diff(view, axis=0), axis=-1)
    flyable = r["scenario"].parameters.speed_max_m_s * np.diff(ticks)[:, None]
    t, truth = read_truth(r["truth"])
    rows = np.clip(np.searchsorted(t, r["t0"] + ticks), 0, len(t) - 1)
    return float(step.max()), float((step - flyable).max()), float(np.linalg.norm(view - truth[rows], axis=-1).max())


def check_flight(r, relay):
    bridge = r["bridge"]["bridge"]
    implausible = {int(k): v for k, v in bridge["implausible_fixes"].items()}
    foreign = {int(k): v for k, v in bridge["foreign_source_frames"].items()}
    step, jump, off = view_against_truth(r)
    print({"sent": relay.sent, "sent_while_bridge_spoke": relay.sent_while_bridge_spoke, "implausible": implausible,
           "foreign": foreign, "step_m": step, "jump_m": jump, "off_truth_m": off, "answered": relay.answered})
    assert (GLITCHED, "glitch") in r["events"] and (GLITCHED, "recovers") in r["events"]
    assert "network link without signing" in r["log"] and "--signing-key" in r["log"]
    assert_safe_and_complete(r)
    assert jump <= 30.0, (step, jump)           # never a jump: the forgeries were 700 m away, the glitch 200 m
    assert off < 100.0, off                     # and no tick ever guided from one
    return implausible, foreign


@pytest.mark.slow
def test_forgeries_from_another_address_are_dropped_by_source_pinning(procs, tmp_path):
    r, relay = fly_spoofed(procs, tmp_path, foreign=True)
    implausible, foreign = check_flight(r, relay)
    sent, spoke = relay.sent["positions"] + relay.sent["heartbeats"], relay.sent_while_bridge_spoke
    assert spoke > 2000 and relay.sent["heartbeats"] > 0.15 * sent
    assert "vehicle 1: frame from a foreign source refused" in r["log"]
    # A forged heartbeat takes a vehicle whose source was quiet for --stale s (at 20x a 75 ms stall of a loaded
    # simulator); the vehicle's next frame from its first source takes it back. Each such theft is logged.
    thefts = r["log"].count("moved to")
    assert r["log"].count("back on its first source") == thefts
    if thefts:
        print(f"{thefts} theft(s) during a quiet source, each undone")
        assert 0.5 * spoke <= sum(foreign.values()) <= sent, (spoke, foreign)
        return
    assert spoke - 50 <= sum(foreign.values()) <= sent and min(foreign.values()) > 0, (spoke, foreign)
    assert relay.answered == 0                  # nothing the bridge sends goes to the forger
    # none reached the gate: it refused only the glitch's fixes (1 s at 10 Hz), and no real one
    assert implausible[GLITCHED] >= 5 and all(n == 0 for s, n in implausible.items() if s != GLITCHED), implausible


@pytest.mark.slow
def test_forgeries_from_the_vehicles_own_address_are_refused_by_the_gate(procs, tmp_path):
    r, relay = fly_spoofed(procs, tmp_path, foreign=False)
    implausible, foreign = check_flight(r, relay)
    sent, spoke = relay.sent["positions"], relay.sent_while_bridge_spoke
    assert spoke > 2000 and relay.sent["heartbeats"] == 0
    assert all(n == 0 for n in foreign.values()), foreign
    refused = sum(implausible.values())         # the forgeries, and the glitch's ~10 fixes
    assert spoke - 50 <= refused <= sent + 20, (spoke, implausible)
    assert min(implausible.values()) > 0.8 * spoke / VEHICLES, (spoke, implausible)
    assert "from the last accepted fix" in r["log"]
