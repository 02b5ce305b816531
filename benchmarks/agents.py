"""One agent per aircraft on loopback (gcs-swarm agent × N beside vehicle_sim --listen tcp; docs/agents.md,
docs/performance.md).

``flights``: scenarios 1 and 3, N = 7, the three schemes, one flight each; judged from vehicle_sim's truth
(separation, obstacle clearance, arrival time against the offline flight's: the bridge's band, 30 % free-leader,
20 % fixed-leader, 50 % no-leader, tests/test_bridge_arducopter.py).

``scale``: N agents (default 50) at real time; every agent's CPU time and resident memory read from /proc over
the formation phase's first ``--window`` seconds, then every process stopped (SIGTERM: each agent holds its
vehicle); the bus payload each agent published per second from its agent.json.

    python benchmarks/agents.py flights [--speedup 10]
    python benchmarks/agents.py scale [--vehicles 50] [--window 30]
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[1] / "tests")]
from bridge_harness import ROOT, Processes, judge, offline, start_swarm  # noqa: E402
from gcs.live import swarmbus  # noqa: E402

BAND = {"free-leader": 0.30, "fixed-leader": 0.20, "no-leader": 0.50}
TICK_S = os.sysconf("SC_CLK_TCK")


def flights(args) -> None:
    from gcs import scenario
    print("| scenario | scheme | agents' exits | t_arrival s (offline) | within band | d_min m | clearance m |")
    print("|---|---|---|---|---|---|---|")
    for cfg in ("scenario1", "scenario3"):
        config = ROOT / "configs" / f"{cfg}.yaml"
        s = scenario.load(config)
        for scheme in ("free-leader", "fixed-leader", "no-leader"):
            tmp = Path(tempfile.mkdtemp(prefix=f"agents-{cfg}-{scheme}-"))
            procs = Processes(tmp)
            try:
                _, agents, (watcher,), _ = start_swarm(procs, tmp, config, scheme, args.speedup, 7)
                codes = [p.wait(timeout=900) for p in agents.values()]
                watcher.wait(timeout=60)
            finally:
                procs.stop_all()
            j = judge(tmp / "truth.csv", tmp / "watch", s)
            off = offline(s, scheme)["t_arrival_s"]
            ok = j["t_arrival"] is not None and abs(j["t_arrival"] - off) <= BAND[scheme] * off
            print(f"| {cfg} | {scheme} | {sorted(set(codes))} | {j['t_arrival'] and round(j['t_arrival'], 1)} "
                  f"({off}) | {'yes' if ok else 'no'} | {j['d_min']:.1f} | {j['clearance']:.1f} |", flush=True)


def sample(pid):
    """(CPU s, resident bytes, proportional set size bytes: its private memory plus its share of the shared)
    of a live process, from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    with open(f"/proc/{pid}/smaps_rollup") as f:
        kb = {line.split(":")[0]: int(line.split()[1]) for line in f if line.split(":")[0] in ("Rss", "Pss")}
    return (int(fields[11]) + int(fields[12])) / TICK_S, kb["Rss"] * 1024, kb["Pss"] * 1024


def scale(args) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=f"agents-scale-{args.vehicles}-"))
    procs = Processes(tmp)
    n = args.vehicles
    t_start = time.monotonic()
    try:
        _, agents, (watcher,), name = start_swarm(procs, tmp, ROOT / args.config, "free-leader", 1, n,
                                                  extra=["--start-timeout", args.start_timeout])
        listener = swarmbus.Bus(name, range(1, n + 1))            # the bus as a watcher hears it
        end = time.monotonic() + 600
        while time.monotonic() < end and not all("formation phase" in p.log_path.read_text() for p in agents.values()):
            assert all(p.poll() is None for p in agents.values()), "an agent ended before the formation"
            time.sleep(1.0)
        started = time.monotonic() - t_start
        before = {k: sample(p.pid) for k, p in agents.items()}
        heard = listener.stats()
        sim_before = sample(procs.procs[0].pid)
        t0 = time.monotonic()
        rss, pss = {k: [] for k in agents}, {k: [] for k in agents}
        while time.monotonic() - t0 < args.window:
            time.sleep(2.0)
            for k, p in agents.items():
                _, r, q = sample(p.pid)
                rss[k].append(r)
                pss[k].append(q)
        after = {k: sample(p.pid) for k, p in agents.items()}
        heard = {k: v - heard[k] for k, v in listener.stats().items() if k in ("received", "bytes_in")}
        listener.close()
        sim_after = sample(procs.procs[0].pid)
        span = time.monotonic() - t0
        load = os.getloadavg()
        for p in agents.values():                                  # each holds its vehicle and writes agent.json
            p.terminate()
        for p in agents.values():
            p.wait(timeout=60)
    finally:
        procs.stop_all()
    cpu = np.array([(after[k][0] - before[k][0]) / span for k in agents])
    mem = np.array([np.mean(rss[k]) for k in agents]) / 2**20
    prop = np.array([np.mean(pss[k]) for k in agents]) / 2**20
    bus = [json.loads((tmp / f"agent{k}" / "agent.json").read_text())["agent"]["bus"] for k in agents
           if (tmp / f"agent{k}" / "agent.json").exists()]
    out = np.array([b["bytes_out_per_s"] for b in bus if b["bytes_out_per_s"]])
    per_msg = np.array([b["bytes_out"] / b["sent"] for b in bus if b["sent"]])
    print(json.dumps({"vehicles": n, "all in formation after s": round(started, 1), "window s": round(span, 1),
                      "agent CPU % of one core": {"mean": round(100 * cpu.mean(), 1), "max": round(100 * cpu.max(), 1)},
                      "agents' CPU in all, cores": round(cpu.sum(), 2),
                      "vehicle_sim CPU, cores": round((sim_after[0] - sim_before[0]) / span, 2),
                      "agent RSS MiB": {"mean": round(mem.mean(), 1), "max": round(mem.max(), 1)},
                      "agent PSS MiB": {"mean": round(prop.mean(), 1), "max": round(prop.max(), 1)},
                      "bus payload heard per vehicle in the window, states/s":
                          round(heard["received"] / span / n, 2),
                      "bus payload heard per vehicle in the window, bytes/s": round(heard["bytes_in"] / span / n, 1),
                      "bus payload published per vehicle over its life, bytes/s": {"mean": round(out.mean(), 1),
                                                                                  "max": round(out.max(), 1)},
                      "bytes per state": round(per_msg.mean(), 1), "agents reporting": len(bus),
                      "load average": load, "run directory": str(tmp)}, indent=2))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    f = sub.add_parser("flights")
    f.add_argument("--speedup", type=float, default=10.0)
    sc = sub.add_parser("scale")
    sc.add_argument("--vehicles", type=int, default=50)
    sc.add_argument("--window", type=float, default=30.0, help="wall s measured from the formation start")
    sc.add_argument("--config", default="configs/scenario1.yaml")
    sc.add_argument("--start-timeout", type=float, default=300.0, help="the agents' --start-timeout: at real time a "
                    "loaded machine launches 50 vehicles over minutes")
    args = p.parse_args()
    (flights if args.what == "flights" else scale)(args)


if __name__ == "__main__":
    main()
