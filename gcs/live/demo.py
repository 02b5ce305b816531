"""``gcs-swarm demo``: the bundled vehicle simulator (7 ArduCopter-like vehicles on loopback UDP) flown by
the bridge through scenario 1 with the free-leader scheme, sped up so it ends in about a minute.

The simulator runs as a separate process (``python -m vehicle_sim``); gcs never imports it.
"""
import logging
import socket
import subprocess
import sys
from importlib import resources
from pathlib import Path

from . import mission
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
            sim.terminate()
            try:
                sim.wait(timeout=10)
            except subprocess.TimeoutExpired:
                sim.kill()
                sim.wait()
    print(f"demo: exit {code}; see {out}/trajectories.png, {out}/metrics.json, {out}/flight.tlog", flush=True)
    return code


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
