"""The bridge's traffic per vehicle: bytes per vehicle-second by message and direction, from a flight.tlog.

    PYTHONPATH=. python benchmarks/link_budget.py [--vehicles 7] [--flavour arducopter] [--config FILE] \
        [--speedup 10] [--radio BITRATE] [--bridge "--rate 4"] [--tlog runs/demo/flight.tlog --time-scale 10]

Without ``--tlog`` it flies what ``gcs-swarm demo`` flies (vehicle_sim and the bridge over loopback UDP, scenario 1,
free leader, 10×; ``--radio`` puts vehicle_sim's SiK-like radio on the link, ``--bridge`` passes more options) into
a temporary run directory and reads its flight.tlog. Up:
what the bridge sent (a frame to target_system 0 or a broadcast shared out among the vehicles); down: what it
took from each vehicle (and, apart, RADIO_STATUS from the ground radio, sysid 51). The flight recorder's TUNNEL
records are written to the tlog only, never sent, and are left out. Vehicle-seconds: the tlog's wall span times
the time scale, over the whole run (boot, take-off and formation) and over the formation phase alone (from the
flight recorder's first record, at the formation's start, to the last setpoint). Prints one table per direction
and the totals; exit 1 when both ways together exceed ``--goal`` B/s per vehicle in the formation phase.
"""
import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from pymavlink import mavutil

ROOT = Path(__file__).resolve().parents[1]
RADIO_SYSID = 51
SETPOINTS = ("SET_POSITION_TARGET_LOCAL_NED", "COMMAND_INT", "COMMAND_LONG")


def read(tlog: Path, bridge_sysid: int = 254):
    """([(wall s, up?, type, bytes, vehicle sysid or 0 for all)] of the tlog, TUNNEL records left out; wall s of the
    first TUNNEL record, the formation's start, or None)."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out, started = [], None
    try:
        while (m := log.recv_match()) is not None:
            kind = m.get_type()
            if kind == "TUNNEL" and started is None:
                started = m._timestamp
            if kind in ("TUNNEL", "BAD_DATA"):
                continue
            up = m.get_srcSystem() == bridge_sysid
            who = getattr(m, "target_system", 0) if up else m.get_srcSystem()
            out.append((m._timestamp, up, kind, len(m.get_msgbuf()), who))
    finally:
        log.close()
    return out, started


def budget(frames, vehicles: int, time_scale: float, start=None, end=None) -> dict:
    """{"up"/"down"/"radio": {type: B per vehicle-second}, "seconds": vehicle s} over [start, end] (wall s)."""
    frames = [f for f in frames if (start is None or f[0] >= start) and (end is None or f[0] <= end)]
    seconds = (frames[-1][0] - frames[0][0]) * time_scale if len(frames) > 1 else float("nan")
    table = {"up": defaultdict(float), "down": defaultdict(float), "radio": defaultdict(float)}
    for _, up, kind, size, who in frames:
        side = "up" if up else ("radio" if who == RADIO_SYSID else "down")
        table[side][kind] += size / seconds / (vehicles if side != "radio" else 1)
    return {"seconds": seconds, **{k: dict(sorted(v.items(), key=lambda kv: -kv[1])) for k, v in table.items()}}


def formation_window(frames, started):
    """(first, last) wall s of the formation phase: from its start (the flight recorder's first record, written at
    the formation's start) to the last guidance setpoint or heading command (the hover setpoints of the climb
    before it are the launch's)."""
    times = [f[0] for f in frames if f[1] and f[2] in SETPOINTS]
    return (started, times[-1]) if times and started is not None else (None, None)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly(tmp: Path, vehicles: int, flavour: str, speedup: float, config, radio, bridge_args) -> Path:
    """vehicle_sim (``--radio`` when given) and gcs-swarm over loopback UDP, as ``gcs-swarm demo`` flies them; the
    bridge's flight.tlog."""
    port, run = free_port(), tmp / "run"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--config", str(config), "--vehicles", str(vehicles),
                            "--flavour", flavour, "--connect", f"udpin:127.0.0.1:{port}", "--speedup", str(speedup),
                            *(["--radio", str(radio)] if radio else [])], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=open(tmp / "sim.out", "w"))
    try:
        time.sleep(1.0)
        done = subprocess.run([sys.executable, "-m", "gcs", "--connect", f"udpout:127.0.0.1:{port}", "--config",
                               str(config), "--vehicles", str(vehicles), "--time-scale", str(speedup), "--log", str(run),
                               "--no-figure", "--plain", *bridge_args], cwd=ROOT, capture_output=True, text=True,
                              timeout=900)
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    print(done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr[-2000:])
    radio_line = [x for x in (tmp / "sim.out").read_text().splitlines() if "radio carried" in x]
    if radio_line:
        print(radio_line[-1].split(": ", 2)[-1])
    return run / "flight.tlog"


def show(name: str, b: dict) -> float:
    print(f"\n{name}: {b['seconds']:.1f} vehicle-seconds")
    total = 0.0
    for side in ("up", "down"):
        rows = b[side]
        total += sum(rows.values())
        print(f"  {side}: {sum(rows.values()):.0f} B/s per vehicle")
        for kind, rate in rows.items():
            print(f"    {kind:32s} {rate:7.1f}")
    if b["radio"]:
        print(f"  RADIO_STATUS from the ground radio: {sum(b['radio'].values()):.1f} B/s (not per vehicle)")
    print(f"  both ways: {total:.0f} B/s per vehicle")
    return total


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--vehicles", type=int, default=7)
    p.add_argument("--flavour", default="arducopter")
    p.add_argument("--config", default=str(ROOT / "configs" / "scenario1.yaml"))
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--radio", type=int, help="vehicle_sim's --radio BITRATE on the link")
    p.add_argument("--bridge", default="", help="more gcs-swarm options, one string (\"--rate 4 --position-rate 2\")")
    p.add_argument("--tlog", help="read this flight.tlog instead of flying (give --time-scale and --vehicles)")
    p.add_argument("--time-scale", type=float, help="the tlog's --time-scale (default --speedup)")
    p.add_argument("--goal", type=float, default=400.0, help="B/s per vehicle, both ways, formation phase")
    p.add_argument("--json", help="write the budgets here")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tlog = Path(a.tlog) if a.tlog else fly(Path(tmp), a.vehicles, a.flavour, a.speedup, a.config, a.radio,
                                               a.bridge.split())
        frames, started = read(tlog)
    scale = a.time_scale or a.speedup
    whole = budget(frames, a.vehicles, scale)
    formation = budget(frames, a.vehicles, scale, *formation_window(frames, started))
    show("whole run", whole)
    total = show("formation phase", formation)
    if a.json:
        Path(a.json).write_text(json.dumps({"whole": whole, "formation": formation}, indent=2) + "\n")
    print(f"\nformation phase, both ways: {total:.0f} B/s per vehicle (goal ≤ {a.goal:.0f})")
    return 0 if total <= a.goal else 1


if __name__ == "__main__":
    sys.exit(main())
