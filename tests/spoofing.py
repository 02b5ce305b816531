"""A forger on the path between vehicle_sim and the bridge (as a router would be), for the spoofing flights
(tests/test_bridge_spoofing.py) and the slow-drift study (benchmarks/spoofing.py)."""
import math
import select
import socket
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import free_port, fly_faulted, read_truth

RATE = 300                     # forged datagrams per second
METRES_PER_DEG = 111_320.0


class SpoofingRelay:
    """Forwards vehicle_sim ↔ bridge datagrams, learning each vehicle's last GLOBAL_POSITION_INT, and forges
    one for each vehicle in turn at ``rate``/s while the watched bridge flies its formation (a forger from
    before the arming is a second source: the bridge arms none of the vehicles it claims,
    tests/test_bridge_boot.py): 700–1,100 m from the last real
    one in a random direction, 1–90 ms after it, with its altitude and velocity. ``foreign``: the forgeries,
    with forged autopilot heartbeats among them, leave from another socket than the relayed traffic.

    A slow drift instead (``drift_m_s``, the vehicles ``drifted``): forgeries of those vehicles only, offset
    from the real position by drift_m_s × the time since the first (a fake flying within the envelope);
    ``rewrite``: no forgeries, but the relayed reports of those vehicles carry the offset (a router that
    rewrites what it forwards)."""

    def __init__(self, bridge_port, foreign, rate=RATE, seed=0, drift_m_s=None, drifted=(), rewrite=False):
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
        self.drift_m_s, self.drifted, self.rewrite, self.drift_from = drift_m_s, set(drifted), rewrite, None
        self.formation_seen, self.next_look = False, 0.0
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
            forging = (bool(self.last) and not self.rewrite and self.bridge_proc is not None
                       and self.bridge_proc.poll() is None and self._formation())
            ready, _, _ = select.select(socks, [], [], max(0.0, due - time.monotonic()) if forging else 0.05)
            for sock in ready:
                self._drain(sock)
            if forging and time.monotonic() >= due:
                self._forge(k)
                k += 1
                due = max(due + 1.0 / self.rate, time.monotonic() - 1.0)

    def _formation(self) -> bool:
        """Whether the watched bridge's log says its formation started (looked at twice a second)."""
        if not self.formation_seen and time.monotonic() >= self.next_look:
            self.next_look = time.monotonic() + 0.5
            self.formation_seen = "formation phase" in self.bridge_proc.log_path.read_text()
        return self.formation_seen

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
                        if self.rewrite and m.get_srcSystem() in self.drifted:
                            data = self._moved(m, *self._drift(m)).pack(self._forger(m.get_srcSystem()))
                self.bridge_side.sendto(data, self.bridge)
            else:
                if self.bridge_proc is not None and self.bridge_proc.poll() is None:
                    self.bridge_heard_at = time.monotonic()
                if self.sim is not None:
                    self.sim_side.sendto(data, self.sim)

    def _forger(self, sysid):
        return self.forgers.setdefault(sysid, mavlink.MAVLink(None, sysid, 1))

    def _drift(self, m):
        """(north, east) m of the slow drift at report m: drift_m_s × the vehicle time since it began, toward
        the north-west."""
        self.drift_from = self.drift_from if self.drift_from is not None else m.time_boot_ms
        d = self.drift_m_s * max(m.time_boot_ms - self.drift_from, 0) * 1e-3
        return d * math.sqrt(0.5), -d * math.sqrt(0.5)

    def _moved(self, m, north_m, east_m, after_ms=0):
        mav = self._forger(m.get_srcSystem())
        lat = m.lat + int(north_m / METRES_PER_DEG * 1e7)
        lon = m.lon + int(east_m / (METRES_PER_DEG * math.cos(math.radians(m.lat * 1e-7))) * 1e7)
        return mav.global_position_int_encode(m.time_boot_ms + after_ms, lat, lon, m.alt, m.relative_alt, m.vx,
                                              m.vy, m.vz, m.hdg)

    def _forge(self, k):
        sysids = sorted(self.drifted & set(self.last)) if self.drift_m_s else sorted(self.last)
        if not sysids:
            return
        sysid = sysids[k % len(sysids)]
        mav = self._forger(sysid)
        if self.foreign and k % 5 == 0:                 # an armed copter in LAND, to win the pin or the mode
            msg = mav.heartbeat_encode(2, 3, 217, 9, 4)
            self.sent["heartbeats"] += 1
        else:
            if self.drift_m_s:
                north, east = self._drift(self.last[sysid])
            else:
                d, bearing = self.rng.uniform(700.0, 1100.0), self.rng.uniform(0.0, 2 * math.pi)
                north, east = d * math.sin(bearing), d * math.cos(bearing)
            msg = self._moved(self.last[sysid], north, east, int(self.rng.integers(1, 90)))
            self.sent["positions"] += 1
        self.forge_side.sendto(msg.pack(mav), self.bridge)
        self.forged_at.append(time.monotonic())


def fly_spoofed(procs, tmp_path, foreign=False, vehicles=5, sim_extra=(), speedup=20, **relay_options):
    """One flight of fly_faulted with the bridge on udpin and a SpoofingRelay between it and vehicle_sim."""
    port = free_port()
    relay = SpoofingRelay(port, foreign, **relay_options)
    try:
        r = fly_faulted(procs, tmp_path, vehicles=vehicles, sim_extra=sim_extra, speedup=speedup,
                        sim_link=["--connect", f"udpout:127.0.0.1:{relay.sim_port}"],
                        bridge_url=f"udpin:127.0.0.1:{port}", during=lambda sim, bridge, url, start: relay.watch(bridge))
    finally:
        relay.close()
    return r, relay


def view_against_truth(r):
    """From the bridge's trajectory.csv: (the largest step of any vehicle between two ticks; the largest step
    beyond what V_max flies in the time since the vehicle was last seen moving there, the time between the
    ticks plus any ticks before at which its position stood still (stale: kept where last heard; after a
    starved simulator the paced clock is held back and t goes back: that counts no time); the largest distance
    at a tick between where the bridge saw a vehicle and where it truly was)."""
    data = np.genfromtxt(r["run"] / "trajectory.csv", delimiter=",", skip_header=1, usecols=(0, 1, 2, 3))
    n = int(data[:, 1].max())
    data = data[:len(data) // n * n].reshape(-1, n, 4)
    ticks, view = data[:, 0, 0], data[:, :, 2:4]
    step = np.linalg.norm(np.diff(view, axis=0), axis=-1)                     # (T-1, N)
    dt = np.maximum(np.diff(ticks), 0.0)
    unseen = np.zeros_like(step)                                               # time spent standing still before
    for k in range(1, len(step)):
        unseen[k] = np.where(step[k - 1] == 0.0, unseen[k - 1] + dt[k - 1], 0.0)
    flyable = r["scenario"].parameters.speed_max_m_s * (dt[:, None] + unseen)
    t, truth = read_truth(r["truth"])
    rows = np.clip(np.searchsorted(t, r["t0"] + ticks), 0, len(t) - 1)
    return float(step.max()), float((step - flyable).max()), float(np.linalg.norm(view - truth[rows], axis=-1).max())
