"""Bridge capacity and latency: the live bridge guiding vehicle_sim's swarm at 10 Hz over loopback, real time.

    PYTHONPATH=. python benchmarks/bridge_capacity.py [--sizes 20,100,250] [--seconds 20]

For each N: vehicle_sim (ArduCopter, scenario 1, --speedup 1) pinned to one core, gcs-swarm pinned to the
other, one udp link; once the formation phase starts, the bridge flies for --seconds, then gets SIGTERM
(hold for all) and writes ``--stats``: ticks (and how many the telemetry started), late ticks (started > 10 %
of the period after due, or longer than the period), tick duration, telemetry-to-setpoint latency (all
vehicles, and each tick's newest position: the bridge's own part). The bridge's CPU over the formation window
(from /proc) per vehicle per tick is given as a ratio to the pymavlink floor (benchmarks/pymavlink_floor.py),
measured in the same run. Every figure of a shared machine should be read as such a ratio.
"""
import argparse
import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from pymavlink_floor import floor_us  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def rss_mb(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pinned(core):
    cores = sorted(os.sched_getaffinity(0))
    return (lambda: os.sched_setaffinity(0, {cores[core % len(cores)]})) if len(cores) > 1 else None


def run(n, seconds, tmp: Path, launch_timeout_s=180.0):
    port = free_port()
    stats = tmp / f"stats_{n}.json"
    bridge_out = open(tmp / f"bridge_{n}.out", "w+")
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--config", str(ROOT / "configs/scenario1.yaml"),
                            "--vehicles", str(n), "--flavour", "arducopter", "--boot-s", "1",
                            "--connect", f"udpout:127.0.0.1:{port}", "--speedup", "1"],
                           cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, preexec_fn=pinned(1))
    bridge = None
    try:
        select.select([sim.stdout], [], [], 30)
        sim.stdout.readline()
        bridge = subprocess.Popen([sys.executable, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}",
                                   "--config", str(ROOT / "configs/scenario1.yaml"), "--vehicles", str(n),
                                   "--plain", "--no-figure", "--stats", str(stats), "--log", str(tmp / f"log_{n}")],
                                  cwd=ROOT, env=ENV, stdout=bridge_out, stderr=subprocess.STDOUT, preexec_fn=pinned(0))
        t_end = time.monotonic() + launch_timeout_s
        while time.monotonic() < t_end and bridge.poll() is None:
            bridge_out.seek(0)
            if "formation phase" in bridge_out.read():
                break
            time.sleep(0.2)
        else:
            raise RuntimeError(f"N={n}: no formation phase (see {bridge_out.name})")
        c0, s0, t0 = cpu_s(bridge.pid), cpu_s(sim.pid), time.monotonic()
        time.sleep(seconds)
        wall = time.monotonic() - t0
        cpu_bridge, cpu_sim = cpu_s(bridge.pid) - c0, cpu_s(sim.pid) - s0
        rss_bridge, rss_sim = rss_mb(bridge.pid), rss_mb(sim.pid)
        bridge.send_signal(signal.SIGTERM)
        bridge.wait(60)
    finally:
        for p in (bridge, sim):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
        sim.stdout.close()
    s = json.loads(stats.read_text())
    return {"n": n, "wall_s": wall, "bridge_core": cpu_bridge / wall, "sim_core": cpu_sim / wall,
            "bridge_us_per_vehicle_tick": cpu_bridge / wall / 10 / n * 1e6, "rss_bridge_mb": rss_bridge,
            "rss_sim_mb": rss_sim, **s}


def main():
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--sizes", default="20,100,250")
    a.add_argument("--seconds", type=float, default=20.0)
    a.add_argument("--json", help="also write every result here")
    args = a.parse_args()
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; shared: read the ratios")
    floor = floor_us(1000, 30)
    print(f"floor (same run): {floor:.1f} us per vehicle per tick")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in map(int, args.sizes.split(",")):
            r = run(n, args.seconds, Path(tmp))
            r["floor_us"] = floor
            results.append(r)
            lat = r["latency_s"]
            print(f"N={n:4d}: bridge {r['bridge_core']:.1%} of a core, {r['bridge_us_per_vehicle_tick']:.0f} us/vehicle/tick"
                  f" = {r['bridge_us_per_vehicle_tick'] / floor:.1f}x floor; sim {r['sim_core']:.1%};"
                  f" ticks {r['ticks']} ({r['ticks_on_telemetry']} on telemetry), late {r['late_fraction']:.1%};"
                  f" tick p50 {r['tick_duration_s']['p50'] * 1e3:.1f} p99 {r['tick_duration_s']['p99'] * 1e3:.1f} ms;"
                  f" latency p50 {lat['p50'] * 1e3:.1f} p99 {lat['p99'] * 1e3:.1f} ms (newest position p50"
                  f" {r['newest_latency_s']['p50'] * 1e3:.1f} p99 {r['newest_latency_s']['p99'] * 1e3:.1f} ms);"
                  f" RSS bridge {r['rss_bridge_mb']:.0f} MB sim {r['rss_sim_mb']:.0f} MB",
                  flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
