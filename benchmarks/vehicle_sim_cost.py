"""What N simulated vehicles with 10 Hz telemetry cost: CPU of the vehicle_sim process at real time.

    PYTHONPATH=. python benchmarks/vehicle_sim_cost.py [--vehicles 50] [--seconds 20]
    PYTHONPATH=. python benchmarks/vehicle_sim_cost.py --sizes 50,150,250 --flying [--seconds 15]

A client on 127.0.0.1 asks every vehicle (target_system 0) for its streams by REQUEST_DATA_STREAM, counts
what arrives, and reads the simulator's user+system CPU time from /proc. Goal: under 25 % of one core.
``--sizes``: a sweep, each N with the vehicles FLYING (GUIDED, force-armed, taken off to 30 m, then a
velocity setpoint per vehicle at 10 Hz, as the bridge sends), position/attitude/VFR_HUD at 10 Hz; the
figure is % of one core per vehicle (goal ≤ 0.5 %), and the µs per vehicle per 10 Hz tick as a ratio to the
pymavlink floor (benchmarks/pymavlink_floor.py) measured in the same run. One link carries at most 250
vehicles (MAVLink sysids are 8 bits; 251-255 are the ground's).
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
FLIGHT = {}                                      # sysid → (altitude m, ground speed m/s), last heard


def cpu_s(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def _drain(sock, parser, counts):
    while True:
        try:
            data, _ = sock.recvfrom(65535)
        except (socket.timeout, BlockingIOError):
            return
        for m in parser.parse_buffer(data) or []:
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
            if m.get_type() == "GLOBAL_POSITION_INT":
                FLIGHT[m.get_srcSystem()] = (m.relative_alt * 1e-3, (m.vx ** 2 + m.vy ** 2) ** 0.5 * 0.01)


def run(vehicles, seconds, streams, hz, flavour, flying=False):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--config", str(ROOT / "configs/scenario1.yaml"),
                             "--vehicles", str(vehicles), "--flavour", flavour, "--boot-s", "0",
                             "--connect", f"udpout:127.0.0.1:{sock.getsockname()[1]}"],
                            stdout=subprocess.PIPE, env=env, preexec_fn=_pin(1))
    try:
        proc.stdout.readline()
        _, peer = sock.recvfrom(65535)
        gcs = mavlink.MAVLink(None, 255, 190)
        parser = mavlink.MAVLink(None)
        for stream_id, rate in streams:
            sock.sendto(gcs.request_data_stream_encode(0, 0, stream_id, rate, 1).pack(gcs), peer)
        counts = {}
        sock.settimeout(0.0)
        if flying:                               # GUIDED, arm (forced), take off; then fly velocity setpoints
            for k in range(1, vehicles + 1):
                for cmd, p in ((mavlink.MAV_CMD_DO_SET_MODE, (1, 4)), (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 2989)),
                               (mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 30))):
                    p = tuple(p) + (0,) * (7 - len(p))
                    sock.sendto(gcs.command_long_encode(k, 1, cmd, 0, *p).pack(gcs), peer)
                if k % 50 == 0:
                    _drain(sock, parser, counts)
            t_fly = time.monotonic() + 14.0      # 30 m at 2.5 m/s
            while time.monotonic() < t_fly:
                _drain(sock, parser, counts)
                time.sleep(0.01)

        def setpoints():
            for k in range(1, vehicles + 1):
                sock.sendto(gcs.set_position_target_local_ned_encode(
                    0, k, 1, mavlink.MAV_FRAME_LOCAL_NED, 2503, 0, 0, 0, 3.0, 4.0, 0, 0, 0, 0, 0.6, 0).pack(gcs), peer)

        end = time.monotonic() + 2.0             # settle
        while time.monotonic() < end:
            _drain(sock, parser, counts)
            time.sleep(0.01)
        counts, t0, c0 = {}, time.monotonic(), cpu_s(proc.pid)
        next_sp = t0
        while time.monotonic() - t0 < seconds:
            if flying and time.monotonic() >= next_sp:
                setpoints()
                next_sp += 0.1
            _drain(sock, parser, counts)
            time.sleep(0.002)
        wall, cpu = time.monotonic() - t0, cpu_s(proc.pid) - c0
    finally:
        proc.terminate()
        proc.wait(10)
    total = sum(counts.values())
    print(f"{flavour}, {vehicles} vehicles{' flying' if flying else ''}, {hz}: {cpu / wall:.1%} of one core, "
          f"{cpu / wall / vehicles:.3%} per vehicle ({total / wall:.0f} msg/s received, "
          f"{total / wall / vehicles:.1f} per vehicle)", flush=True)
    if FLIGHT:
        alt, speed = zip(*FLIGHT.values())
        print(f"    flying: {sum(a > 25 for a in alt)}/{vehicles} above 25 m, ground speed {min(speed):.1f}.."
              f"{max(speed):.1f} m/s")
        FLIGHT.clear()
    for k in sorted(counts):
        print(f"    {k:22s} {counts[k] / wall / vehicles:5.1f} Hz per vehicle")
    return cpu / wall / vehicles


def _pin(core):
    cores = sorted(os.sched_getaffinity(0))
    return (lambda: os.sched_setaffinity(0, {cores[core % len(cores)]})) if len(cores) > 1 else None


def main():
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--vehicles", type=int, default=50)
    a.add_argument("--seconds", type=float, default=20.0)
    a.add_argument("--flavour", default="arducopter")
    a.add_argument("--sizes", help="a sweep of N, e.g. 50,150,250 (implies --flying)")
    a.add_argument("--flying", action="store_true", help="arm, take off and fly velocity setpoints at 10 Hz")
    args = a.parse_args()
    print(f"machine: {os.cpu_count()} cores, {os.uname().machine}, Python {sys.version.split()[0]} (shared machine)")
    position = [(mavlink.MAV_DATA_STREAM_POSITION, 10), (mavlink.MAV_DATA_STREAM_EXTRA1, 10),
                (mavlink.MAV_DATA_STREAM_EXTRA2, 10), (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 1)]
    if args.sizes:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from pymavlink_floor import floor_us
        floor = floor_us(1000, 30)
        print(f"pymavlink floor (same run): {floor:.1f} us per vehicle per tick")
        for n in map(int, args.sizes.split(",")):
            share = run(n, args.seconds, position, "position/attitude/VFR_HUD at 10 Hz", args.flavour, flying=True)
            print(f"    N={n}: {share:.3%} of a core per vehicle = {share * 1e5:.0f} us per vehicle per 10 Hz tick"
                  f" = {share * 1e5 / floor:.1f}x the floor")
        return
    run(args.vehicles, args.seconds, position, "position/attitude/VFR_HUD at 10 Hz, status 1 Hz", args.flavour,
        args.flying)
    run(args.vehicles, args.seconds, [(mavlink.MAV_DATA_STREAM_ALL, 10)], "every stream at 10 Hz", args.flavour,
        args.flying)


if __name__ == "__main__":
    main()
