"""The flight recorder, measured (docs/replay.md): live flights over loopback (vehicle_sim and the bridge as
processes), each flight's own tlog replayed by ``gcs-swarm replay``, once as is and once with numpy held to its
baseline SIMD (``NPY_DISABLE_CPU_FEATURES=X86_V3``); the replay's last line, its run time, and the tlog's
size with and without the records.

Flights: the demo (7 copters, scenario 1, 12×); 5 copters at 20× (as tests/test_bridge_faults.py) with
30 % loss, with 200 ms latency, and with vehicle 5 silent 60 s after arming; and ``agents``: the demo's agents
(``gcs-swarm demo --agents``, 5 copters on configs/short.yaml at 8×), each agent's own log replayed.

    python benchmarks/replay_exactness.py [--out DIR] [--flights demo,loss30,latency200,silent,agents]
"""
import argparse
import subprocess
import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[1] / "tests")]
from bridge_harness import ENV, ROOT, SCENARIO1, Processes, fly_faulted, replay_log  # noqa: E402
from gcs.study import recorder  # noqa: E402
from pymavlink import mavutil  # noqa: E402

FAULTS = {"loss30": ["--loss", "0.3"], "latency200": ["--latency", "0.2"], "silent": ["--silent", "5@60"]}
BASELINE_SIMD = {"NPY_DISABLE_CPU_FEATURES": "X86_V3"}
SHORT = ROOT / "configs" / "short.yaml"


def demo(out: Path) -> Path:
    subprocess.run([sys.executable, "-m", "gcs", "demo", "--log", str(out), "--plain", "--speedup", "12",
                    "--no-figure"], env=ENV, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, check=True,
                   timeout=300)
    return out / "flight.tlog"


def agents(out: Path) -> list[Path]:
    subprocess.run([sys.executable, "-m", "gcs", "demo", "--agents", "--config", str(SHORT), "--vehicles", "5",
                    "--speedup", "8", "--log", str(out), "--plain", "--no-figure"], env=ENV, cwd=ROOT,
                   stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, timeout=300)
    return sorted(out.glob("agent*/flight.tlog"))


def faulted(out: Path, fault) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    procs = Processes(out)
    try:
        fly_faulted(procs, out, sim_extra=fault)
    finally:
        procs.stop_all()
    return out / "run" / "flight.tlog"


def record_bytes(tlog: Path) -> int:
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    total = 0
    while (m := log.recv_msg()) is not None:
        if m.get_type() == "TUNNEL" and m.payload_type == recorder.PAYLOAD_TYPE:
            total += len(m.get_msgbuf()) + 8
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/replay-exactness")
    ap.add_argument("--flights", default="demo,loss30,latency200,silent,agents")
    args = ap.parse_args()
    out = Path(args.out)
    print("| flight | tlog MB | records MB | replay | s | with NPY_DISABLE_CPU_FEATURES=X86_V3 |")
    print("|---|---|---|---|---|---|")
    for name in args.flights.split(","):
        if name == "agents":
            logs, config = [(f"agent {t.parent.name[5:]}", t) for t in agents(out / name)], SHORT
        else:
            logs = [(name, demo(out / name) if name == "demo" else faulted(out / name, FAULTS[name]))]
            config = SCENARIO1
        for label, tlog in logs:
            lines = []
            for env in ({}, BASELINE_SIMD):
                started = time.monotonic()
                code, last, _ = replay_log(tlog, out / f"{name}-replay", config, env=env)
                lines.append((f"exit {code}: {last}", time.monotonic() - started))
            print(f"| {label} | {tlog.stat().st_size / 1e6:.2f} | {record_bytes(tlog) / 1e6:.2f} | {lines[0][0]} | "
                  f"{lines[0][1]:.1f} | {lines[1][0]} |", flush=True)


if __name__ == "__main__":
    main()
