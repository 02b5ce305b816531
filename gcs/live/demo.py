"""``gcs-swarm demo``: the bundled vehicle simulator (7 ArduCopter-like vehicles on loopback UDP) flown by
the bridge through scenario 1 with the free-leader scheme, sped up so it ends in about a minute.

``--agents``: the same swarm flown by one ``gcs-swarm agent`` process per vehicle (vehicle_sim ``--listen tcp``,
one port each), watched in this process by ``gcs-swarm watch``, which writes the run directory.

The simulator runs as a separate process (``python -m vehicle_sim``); gcs never imports it.
"""
import json
import logging
import os
import socket
import subprocess
import sys
from importlib import resources
from pathlib import Path

from . import mission, watch
from .. import scenario

log = logging.getLogger(__name__)


def embedded_scenario() -> Path:
    return Path(str(resources.files("gcs") / "scenarios" / "scenario1.yaml"))


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def simulator_command(config, vehicles, seed, flavour, connect, speedup, truth_csv) -> list[str]:
    return [sys.executable, "-m", "vehicle_sim", "--config", str(config), "--vehicles", str(vehicles),
            "--seed", str(seed), "--flavour", flavour, "--connect", connect, "--speedup", str(speedup),
            "--log", str(truth_csv)]


def run(args) -> int:
    config = Path(args.config) if args.config else embedded_scenario()
    s = scenario.load(config)
    out = Path(args.log or "runs/demo")
    out.mkdir(parents=True, exist_ok=True)
    if args.agents:
        return run_agents(args, config, s, out)
    port = free_udp_port()
    n = args.vehicles or 7
    cmd = simulator_command(config, n, args.seed, args.flavour, f"udpout:127.0.0.1:{port}", args.speedup,
                            out / "truth.csv")
    print(f"demo: vehicle_sim with {n} {args.flavour} vehicles at {args.speedup:g}x on udp {port}; "
          f"run directory {out}", flush=True)
    with open(out / "vehicle_sim.log", "w") as sim_log:
        sim = subprocess.Popen(cmd, stdout=sim_log, stderr=subprocess.STDOUT)
        try:
            o = mission.Options(connect=(f"udpin:127.0.0.1:{port}",), sysids=tuple(range(1, n + 1)), scenario=s,
                                scheme=mission.Scheme(args.scheme), rate_hz=args.rate, time_scale=args.speedup,
                                on_arrival=args.on_arrival, on_exit=args.on_exit, log_dir=str(out),
                                figure=not args.no_figure, seed=args.seed, tty=False if args.plain else None)
            code = mission.fly(o)
        finally:
            stop([sim])
    print(f"demo: exit {code}; in {out}/: " + ", ".join(sorted(p.name for p in out.iterdir() if p.is_file())), flush=True)
    return code


def stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_agents(args, config, s, out) -> int:
    """vehicle_sim with one TCP port per vehicle, one agent process per vehicle, the watch here."""
    n, name = args.vehicles or 7, f"demo-{os.getpid()}"
    cmd = simulator_command(config, n, args.seed, args.flavour, "", args.speedup, out / "truth.csv")
    cmd[cmd.index("--connect"):cmd.index("--connect") + 2] = ["--listen", "tcp", "--base-port", "0"]
    print(f"demo: vehicle_sim with {n} {args.flavour} vehicles at {args.speedup:g}x, one TCP port each, and {n} "
          f"agents on swarm {name}; run directory {out}", flush=True)
    procs, logs = [], []
    try:
        logs.append(open(out / "vehicle_sim.log", "w"))
        sim = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=logs[-1])
        procs.append(sim)
        links = json.loads(sim.stdout.readline() or "{}").get("links")
        if not links:
            print("demo: vehicle_sim did not start (see vehicle_sim.log)", flush=True)
            return mission.EXIT_FAILED
        for sysid, (host, port) in links:
            logs.append(open(out / f"agent{sysid}.log", "w"))
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "gcs", "agent", "--connect", f"tcp:{host}:{port}", "--sysid", str(sysid),
                 "--vehicles", str(n), "--config", str(config), "--scheme", args.scheme, "--rate", str(args.rate),
                 "--swarm-name", name, "--time-scale", str(args.speedup), "--on-arrival", args.on_arrival,
                 "--on-exit", args.on_exit, "--log", str(out / f"agent{sysid}"), "--plain"],
                stdout=logs[-1], stderr=subprocess.STDOUT))
        code = watch.Watch(watch.Options(s, mission.Scheme(args.scheme), n, name, rate_hz=args.rate,
                                         time_scale=args.speedup, log_dir=str(out), figure=not args.no_figure,
                                         tty=False if args.plain else None)).run()
        codes = [p.wait(timeout=60) for p in procs[1:]]
    finally:
        stop(procs)
        for f in logs:
            f.close()
    print(f"demo: watch exit {code}, agents exit {codes}; see {out}/trajectories.png, {out}/metrics.json, "
          f"{out}/agent*.log", flush=True)
    return code if code else max(codes)


def add_arguments(p) -> None:
    p.add_argument("--config", help="scenario YAML (default: the embedded scenario 1)")
    p.add_argument("--scheme", choices=[x.value for x in mission.Scheme], default="free-leader")
    p.add_argument("--vehicles", type=int, default=7)
    p.add_argument("--flavour", choices=("arducopter", "arduplane", "px4"), default="arducopter")
    p.add_argument("--speedup", type=float, default=10.0, help="simulated seconds per wall second")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate", type=float, default=10.0)
    p.add_argument("--on-arrival", choices=mission.ACTIONS, default="hold")
    p.add_argument("--on-exit", choices=mission.ACTIONS, default="hold")
    p.add_argument("--log", metavar="DIR", default="runs/demo", help="run directory (default runs/demo)")
    p.add_argument("--no-figure", action="store_true")
    p.add_argument("--plain", action="store_true", help="plain log lines even on a terminal")
    p.add_argument("--agents", action="store_true", help="one gcs-swarm agent process per vehicle over the swarm "
                   "bus, watched by gcs-swarm watch (docs/agents.md)")
