"""``gcs-swarm demo``: the bundled vehicle simulator (7 ArduCopter-like vehicles on loopback UDP) flown by
the bridge through scenario 1 with the free-leader scheme, sped up so it ends in about a minute.

``--radio BITRATE``: the same flight on one emulated SiK telemetry radio (vehicle_sim ``--radio``), the bridge at
the rates that fit one (``RADIO_RATES``: docs/bridge.md, the link budget).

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
import time
from importlib import resources
from pathlib import Path

from . import flyargs, mission, swarmbus, watch
from ..study import runlog
from .. import scenario

log = logging.getLogger(__name__)
AGENTS_END_WALL_S = 30.0          # after the watch saw the arrival: each agent's hold, its confirmation, its logs
RATE_HZ = 10.0                    # the formation rate without --radio; positions at it
# with --radio: (formation rate, position rate) Hz per flavour. A copter's setpoint goes out every tick (its
# setpoint timeout is two periods) and is 65 B, its position 40 B: 4 Hz and 2 Hz keep a copter near 380 B/s both
# ways; a plane's heading command holds, so its loop stays at 10 Hz, positions at 5 Hz
RADIO_RATES = {"arducopter": (4.0, 2.0), "px4": (4.0, 2.0), "arduplane": (10.0, 5.0)}


def embedded_scenario() -> Path:
    return Path(str(resources.files("gcs") / "scenarios" / "scenario1.yaml"))


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def simulator_command(config, vehicles, seed, flavour, connect, speedup, truth_csv, radio_bps=None) -> list[str]:
    return [sys.executable, "-m", "vehicle_sim", "--config", str(config), "--vehicles", str(vehicles),
            "--seed", str(seed), "--flavour", flavour, "--connect", connect, "--speedup", str(speedup),
            "--log", str(truth_csv), *(["--radio", f"{radio_bps:g}"] if radio_bps else [])]


def rates(args) -> tuple[float, float | None]:
    """(formation rate, position rate or None: the formation rate) Hz: as given, else by ``--radio``."""
    rate, position = RADIO_RATES[args.flavour] if args.radio else (RATE_HZ, None)
    return args.rate or rate, args.position_rate or (position if not args.rate else None)


def run(args) -> int:
    why = swarmbus.missing() if args.agents else None
    if why is not None:
        print(f"gcs-swarm demo --agents: error: {why}", file=sys.stderr)
        return mission.EXIT_CONFIG
    if args.agents and args.radio:
        print("gcs-swarm demo: error: --radio is for one bridge on one radio, not --agents", file=sys.stderr)
        return mission.EXIT_CONFIG
    config = Path(args.config) if args.config else embedded_scenario()
    s = scenario.load(config)
    out = Path(args.log or "runs/demo")
    out.mkdir(parents=True, exist_ok=True)
    clear(out)
    if args.agents:
        return run_agents(args, config, s, out)
    port = free_udp_port()
    n = args.vehicles or 7
    cmd = simulator_command(config, n, args.seed, args.flavour, f"udpout:127.0.0.1:{port}", args.speedup,
                            out / "truth.csv", args.radio)
    rate_hz, position_hz = rates(args)
    radio = (f" through one {args.radio:g} bit/s radio (--rate {rate_hz:g} --position-rate {position_hz or rate_hz:g})"
             if args.radio else "")
    print(f"demo: vehicle_sim with {n} {args.flavour} vehicles at {args.speedup:g}x on udp {port}{radio}; "
          f"run directory {out}", flush=True)
    with open(out / "vehicle_sim.log", "w") as sim_log:
        sim = subprocess.Popen(cmd, stdout=sim_log, stderr=subprocess.STDOUT)
        try:
            o = mission.Options(connect=(f"udpin:127.0.0.1:{port}",), sysids=tuple(range(1, n + 1)), scenario=s,
                                scheme=mission.Scheme(args.scheme), rate_hz=rate_hz, position_rate_hz=position_hz,
                                time_scale=args.speedup,
                                on_arrival=args.on_arrival, on_exit=args.on_exit, log_dir=str(out),
                                figure=not args.no_figure, seed=args.seed, tty=False if args.plain else None)
            code = mission.fly(o)
        finally:
            stop([sim])
    print(f"demo: exit {code}; {listing(out)}", flush=True)
    return code


OUTPUTS = ("flight.tlog", *runlog.OUTPUTS, "truth.csv", "vehicle_sim.log")
AGENT_OUTPUTS = ("agent.json", "flight.tlog", "trajectory.csv", "metrics.json", "scenario.yaml")


def clear(out: Path) -> None:
    """Remove what an earlier demo wrote into out (its files only: nothing else there is touched), so that no
    old output lies beside the new ones."""
    for name in OUTPUTS:
        (out / name).unlink(missing_ok=True)
    for p in list(out.iterdir()):
        if agent_id(p) is not None and p.is_file():
            p.unlink()
        elif agent_id(p) is not None:
            for name in AGENT_OUTPUTS:
                (p / name).unlink(missing_ok=True)
            if not any(p.iterdir()):
                p.rmdir()


def agent_id(p: Path) -> int | None:
    """N for an agent's screen log agentN.log or its run directory agentN/ (demo --agents), else None."""
    log = p.name.endswith(".log")
    stem = p.name[5:-4] if log else p.name[5:]
    ours = p.name.startswith("agent") and stem.isdigit() and (p.is_file() if log else p.is_dir())
    return int(stem) if ours else None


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
    rate_hz, position_hz = rates(args)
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
                 "--vehicles", str(n), "--config", str(config), "--scheme", args.scheme, "--rate", str(rate_hz),
                 *(["--position-rate", str(position_hz)] if position_hz else []),
                 "--swarm-name", name, "--time-scale", str(args.speedup), "--on-arrival", args.on_arrival,
                 "--on-exit", args.on_exit, "--log", str(out / f"agent{sysid}"), "--plain"],
                stdout=logs[-1], stderr=subprocess.STDOUT))
        code = watch.Watch(watch.Options(s, mission.Scheme(args.scheme), n, name, rate_hz=rate_hz,
                                         time_scale=args.speedup, log_dir=str(out), figure=not args.no_figure,
                                         tty=False if args.plain else None)).run()
        codes = wait_agents(procs[1:], AGENTS_END_WALL_S if code == mission.EXIT_OK else
                            (s.arrival.time_limit_s + AGENTS_END_WALL_S) / args.speedup + AGENTS_END_WALL_S)
    finally:
        stop(procs)
        for f in logs:
            f.close()
    final = code if code else max(codes)
    print(f"demo: exit {final} (watch {code}, agents {' '.join(map(str, codes))}); {listing(out)}", flush=True)
    return final


def wait_agents(agents, timeout_wall_s: float) -> list:
    """Each agent's exit code, waiting at most timeout_wall_s in all (those still flying then are stopped
    by ``stop``, their code EXIT_FAILED)."""
    end, codes = time.monotonic() + timeout_wall_s, []
    for k, p in enumerate(agents, 1):
        try:
            codes.append(p.wait(timeout=max(0.0, end - time.monotonic())))
        except subprocess.TimeoutExpired:
            print(f"demo: agent {k} still running {timeout_wall_s:.0f} s after the watch ended: stopped", flush=True)
            codes.append(mission.EXIT_FAILED)
    return codes


def listing(out: Path) -> str:
    """The run directory's files as the demo's last lines name them: the others on one line, then the agents'
    as two patterns, agentN.log and agentN/ with what those hold (a file only some hold, with their N)."""
    paths = sorted(out.iterdir())
    names = [p.name + ("/" if p.is_dir() else "") for p in paths if agent_id(p) is None]
    logs = [agent_id(p) for p in paths if agent_id(p) is not None and p.is_file()]
    dirs = {agent_id(p): {q.name for q in p.iterdir()} for p in paths if agent_id(p) is not None and p.is_dir()}
    if not (names or logs or dirs):
        return f"nothing written in {out}/"
    if not (logs or dirs):
        return f"in {out}/: " + ", ".join(names)
    lines = [f"in {out}/:", "  " + ", ".join(names)] if names else [f"in {out}/:"]
    if logs:
        lines.append(f"  agentN.log, N = {spans(logs)}: each agent's screen")
    if dirs:
        held = sorted(set().union(*dirs.values()))
        lines.append(f"  agentN/, N = {spans(dirs)}: " + ", ".join(
            name if all(name in d for d in dirs.values()) else
            f"{name} (N = {spans([n for n, d in dirs.items() if name in d])})" for name in held))
    return "\n".join(lines)


def spans(ids) -> str:
    """Sorted ids as runs: [1, 2, 3, 5] → '1-3, 5'."""
    ids, runs = sorted(ids), []
    for i in ids:
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}-{b}" if b > a else str(a) for a, b in runs)


def add_arguments(p) -> None:
    p.add_argument("--config", help="scenario YAML (default: the embedded scenario 1)")
    p.add_argument("--scheme", choices=[x.value for x in mission.Scheme], default="free-leader",
                   help=flyargs.SCHEME_HELP)
    p.add_argument("--vehicles", type=int, default=7, help="swarm size")
    p.add_argument("--flavour", choices=("arducopter", "arduplane", "px4"), default="arducopter",
                   help="the autopilot vehicle_sim speaks as")
    p.add_argument("--speedup", type=float, default=10.0, help="simulated seconds per wall second")
    p.add_argument("--seed", type=int, default=0, help="the start positions' seed")
    p.add_argument("--rate", type=flyargs.positive, help=f"formation loop rate, Hz of vehicle time (default "
                   f"{RATE_HZ:g}; with --radio: 4 for copters)")
    p.add_argument("--position-rate", type=flyargs.positive, metavar="HZ", help="GLOBAL_POSITION_INT asked at this "
                   "rate (default: --rate; with --radio and no --rate: 2 Hz for copters, 5 for planes)")
    p.add_argument("--radio", type=flyargs.positive, metavar="BITRATE", help="fly on one emulated SiK telemetry "
                   "radio of this air rate (vehicle_sim --radio 57600), the bridge at the rates that fit one "
                   "(docs/bridge.md, the link budget)")
    p.add_argument("--on-arrival", choices=mission.ACTIONS, default="hold", help="every vehicle's action on arrival")
    p.add_argument("--on-exit", choices=mission.ACTIONS, default="hold", help="on Ctrl-C, a lost link or an error")
    p.add_argument("--log", metavar="DIR", default="runs/demo",
                   help="run directory; the files an earlier demo wrote there are removed first, nothing else "
                        "(default runs/demo)")
    p.add_argument("--no-figure", action="store_true", help="skip trajectories.png and replay.html")
    p.add_argument("--plain", action="store_true", help="plain log lines even on a terminal")
    p.add_argument("--agents", action="store_true", help="one gcs-swarm agent process per vehicle over the swarm "
                   "bus, watched by gcs-swarm watch (docs/agents.md)")
