"""Real-process harness for the bridge tests: vehicle_sim and gcs-swarm as separate processes over real
loopback sockets, bounded waits, cleanup by PID, and judgement from the simulator's ground truth."""
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO1 = ROOT / "configs" / "scenario1.yaml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Processes:
    """Every process a test starts; ``stop_all`` ends them by PID (SIGTERM, then SIGKILL)."""

    def __init__(self, tmp: Path):
        self.tmp, self.procs = tmp, []

    def start(self, name, args, stdout=None):
        out = open(self.tmp / f"{name}.out", "w")
        p = subprocess.Popen([sys.executable, "-m", *map(str, args)], cwd=ROOT, env=ENV,
                             stdout=stdout or out, stderr=out if stdout else subprocess.STDOUT)
        p.log_path = self.tmp / f"{name}.out"
        self.procs.append(p)
        return p

    def stop_all(self):
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
            if p.stdout:
                p.stdout.close()


def start_sim(procs, flavour, link_args, speedup, truth, vehicles=7, seed=0, extra=()):
    """Start vehicle_sim; return (process, its READY line's links) after at most 30 s."""
    p = procs.start("vehicle_sim", ["vehicle_sim", "--config", SCENARIO1, "--vehicles", vehicles, "--seed", seed,
                                    "--flavour", flavour, *link_args, "--speedup", speedup, "--log", truth, *extra],
                    stdout=subprocess.PIPE)
    ready, _, _ = select.select([p.stdout], [], [], 30)
    assert ready, "vehicle_sim printed no READY line within 30 s"
    line = json.loads(p.stdout.readline())
    assert line["ready"], line
    return p, line["links"]


def start_bridge(procs, connects, scheme, speedup, log_dir, vehicles=7, extra=()):
    args = ["gcs"]
    for c in connects:
        args += ["--connect", c]
    args += ["--config", SCENARIO1, "--scheme", scheme, "--vehicles", vehicles, "--log", log_dir,
             "--time-scale", speedup, "--plain", *extra]
    return procs.start("gcs_swarm", args)


def wait_exit(p, timeout_s) -> int:
    try:
        return p.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"process did not end within {timeout_s} s; log:\n{p.log_path.read_text()[-3000:]}")


def vehicle_modes(url, sysids, timeout_s=20.0) -> dict:
    """custom_mode of each sysid as the simulator now reports it: our own connection, fresh heartbeats."""
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(url, source_system=200, source_component=191)
    modes, end, next_hb = {}, time.monotonic() + timeout_s, 0.0
    try:
        while time.monotonic() < end and set(modes) != set(sysids):
            if time.monotonic() >= next_hb:
                conn.mav.heartbeat_send(6, 8, 0, 0, 4)
                next_hb = time.monotonic() + 0.2
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcComponent() == 1 and msg.get_srcSystem() in sysids:
                modes[msg.get_srcSystem()] = msg.custom_mode
    finally:
        conn.close()
    return modes


# --- ground truth ---
def read_truth(path):
    """truth.csv → t (T,), position (T, N, 2); rows grouped by time, ids 1..N."""
    data = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=(0, 1, 2, 3))
    n = int(data[:, 1].max())
    t_len = len(data) // n
    data = data[:t_len * n].reshape(t_len, n, 4)
    return data[:, 0, 0], data[:, :, 2:4]


def read_neighbors(trajectory_csv, n):
    """The bridge's trajectory.csv → tick times (T,) and neighbours (T, N, 2) as 0-based indices, −1 empty."""
    times, nbs = [], []
    with open(trajectory_csv) as f:
        next(f)
        for k, line in enumerate(f):
            cells = line.rstrip("\n").split(",")
            if k % n == 0:
                times.append(float(cells[0]))
                nbs.append(np.full((n, 2), -1))
            ids = [int(x) - 1 for x in cells[7].split(";") if x]
            nbs[-1][int(cells[1]) - 1, :len(ids)] = ids
    return np.array(times), np.array(nbs)


def judge(truth_csv, run_dir, scenario):
    """Metrics from the simulator's ground truth: the formation phase starts at the vehicles' clock reading the
    bridge recorded (formation_start_boot_s); d_mean uses the neighbours the guidance chose at each tick."""
    from gcs import metrics
    t, pos = read_truth(truth_csv)
    bridge = json.loads((Path(run_dir) / "metrics.json").read_text())
    t0 = min(bridge["bridge"]["formation_start_boot_s"].values())
    n = pos.shape[1]
    target = scenario.target.position_at(np.maximum(t - t0, 0.0))
    inside = (np.linalg.norm(pos.mean(axis=1) - target, axis=-1) <= scenario.arrival.radius_m) & (t >= t0)
    t_arrival = float(t[np.argmax(inside)] - t0) if inside.any() else None
    d_min_t, _ = metrics.pair_extremes(pos)
    # d_min over take-off, wait and formation up to arrival (after it, planes circle their LOITER points at
    # one altitude: see docs/bridge.md, "what is left out")
    until = t <= (t0 + t_arrival if t_arrival is not None else np.inf)
    obstacles = scenario.obstacle_arrays
    clearance = metrics.obstacle_clearance(pos, obstacles.center_m, obstacles.radius_m)
    ticks, nbs = read_neighbors(Path(run_dir) / "trajectory.csv", n)
    rows = np.clip(np.searchsorted(t, t0 + ticks), 0, len(t) - 1)
    d_mean = float(np.nanmean(metrics.d_mean(pos[rows], nbs)))
    return {"t0": t0, "t_arrival": t_arrival, "d_min": float(np.nanmin(d_min_t[until])),
            "clearance": float(clearance.min()), "d_mean": d_mean, "bridge": bridge}


def offline(scenario, scheme, n=7, seed=0):
    from gcs import metrics, simulate
    from gcs.control import Scheme
    flight = simulate.fly(scenario, Scheme(scheme), n, seed)
    return metrics.summary(flight, scenario, Scheme(scheme), seed)


def send_sigint_when(p, condition, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            p.send_signal(signal.SIGINT)
            return True
        assert p.poll() is None, p.log_path.read_text()[-3000:]
        time.sleep(0.1)
    return False


def fly_and_judge(procs, tmp, flavour, scheme, speedup, connects_for=None, sim_links=None, extra=(), timeout_s=150):
    """One whole flight: sim bound on loopback, bridge connected to it, bridge exit code, truth judgement and
    the modes the simulator reports afterwards."""
    from gcs import scenario
    truth, run = tmp / "truth.csv", tmp / "run"
    if sim_links is None:
        port = free_port()
        sim_links = ["--connect", f"udpin:127.0.0.1:{port}"]
    sim, links = start_sim(procs, flavour, sim_links, speedup, truth)
    connects = connects_for(links) if connects_for else [f"udpout:127.0.0.1:{links[0][-1][1]}"]
    bridge = start_bridge(procs, connects, scheme, speedup, run, extra=extra)
    code = wait_exit(bridge, timeout_s)
    log = bridge.log_path.read_text()
    modes = {}
    for url, link in zip(connects, links) if len(connects) > 1 else [(connects[0], links[0])]:
        modes.update(vehicle_modes(url, link[:-1]))
    sim.terminate()                              # flushes and closes truth.csv
    wait_exit(sim, 20)
    s = scenario.load(SCENARIO1)
    return code, log, judge(truth, run, s), offline(s, scheme), modes, s
