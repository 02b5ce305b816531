"""What N simulated vehicles with 10 Hz telemetry cost: CPU of the vehicle_sim process at real time.

    PYTHONPATH=. python benchmarks/vehicle_sim_cost.py [--vehicles 50] [--seconds 20]

A client on 127.0.0.1 asks every vehicle (target_system 0) for its streams by REQUEST_DATA_STREAM, counts
what arrives, and reads the simulator's user+system CPU time from /proc. Goal: under 25 % of one core.
"""
import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def run(vehicles, seconds, streams, hz, flavour):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--config", str(ROOT / "configs/scenario1.yaml"),
                             "--vehicles", str(vehicles), "--flavour", flavour,
                             "--connect", f"udpout:127.0.0.1:{sock.getsockname()[1]}"],
                            stdout=subprocess.PIPE, env=env)
    try:
        proc.stdout.readline()
        _, peer = sock.recvfrom(65535)
        gcs = mavlink.MAVLink(None, 255, 190)
        parser = mavlink.MAVLink(None)
        for stream_id, rate in streams:
            sock.sendto(gcs.request_data_stream_encode(0, 0, stream_id, rate, 1).pack(gcs), peer)
        time.sleep(2.0)                          # settle
        counts, t0, c0 = {}, time.monotonic(), cpu_s(proc.pid)
        while time.monotonic() - t0 < seconds:
            try:
                data, _ = sock.recvfrom(65535)
            except socket.timeout:
                continue
            for m in parser.parse_buffer(data) or []:
                counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        wall, cpu = time.monotonic() - t0, cpu_s(proc.pid) - c0
    finally:
        proc.terminate()
        proc.wait(10)
    total = sum(counts.values())
    print(f"{flavour}, {vehicles} vehicles, {hz}: {cpu / wall:.1%} of one core "
          f"({total / wall:.0f} msg/s received, {total / wall / vehicles:.1f} per vehicle)")
    for k in sorted(counts):
        print(f"    {k:22s} {counts[k] / wall / vehicles:5.1f} Hz per vehicle")


def main():
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--vehicles", type=int, default=50)
    a.add_argument("--seconds", type=float, default=20.0)
    a.add_argument("--flavour", default="arducopter")
    args = a.parse_args()
    print(f"machine: {os.cpu_count()} cores, {os.uname().machine}, Python {sys.version.split()[0]}")
    position = [(mavlink.MAV_DATA_STREAM_POSITION, 10), (mavlink.MAV_DATA_STREAM_EXTRA1, 10),
                (mavlink.MAV_DATA_STREAM_EXTRA2, 10), (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 1)]
    run(args.vehicles, args.seconds, position, "position/attitude/VFR_HUD at 10 Hz, status 1 Hz", args.flavour)
    run(args.vehicles, args.seconds, [(mavlink.MAV_DATA_STREAM_ALL, 10)], "every stream at 10 Hz", args.flavour)


if __name__ == "__main__":
    main()
