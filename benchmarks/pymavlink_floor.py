"""The pymavlink floor: what one vehicle costs a ground station per tick before any guidance.

    PYTHONPATH=. python benchmarks/pymavlink_floor.py [--vehicles 1000] [--ticks 50]

Per vehicle per tick: two telemetry datagrams (GLOBAL_POSITION_INT, ATTITUDE, packed beforehand and sent
over loopback UDP by this process, not timed) are received and parsed with pymavlink, and one
SET_POSITION_TARGET_LOCAL_NED is packed and sent over loopback UDP (to a socket drained untimed). The figure
is the process CPU time of the timed part per vehicle per tick; the bridge's own cost is reported as a ratio
to it (benchmarks/bridge_capacity.py runs this in the same session).
"""
import argparse
import os
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def _sock(bufsize=1 << 24):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, bufsize)
    s.bind(("127.0.0.1", 0))
    return s


def floor_us(vehicles: int = 1000, ticks: int = 50) -> float:
    """CPU µs per vehicle per tick of the floor loop (best half of the ticks' mean)."""
    rx, sink, tx = _sock(), _sock(), _sock()
    rx.setblocking(False)
    frames = []
    for k in range(vehicles):
        enc = mavlink.MAVLink(None, srcSystem=k % 250 + 1, srcComponent=1)
        frames.append(enc.global_position_int_encode(1000, 473977420 + k, 85455940, 600000, 30000, 500, 20, 0,
                                                     9000).pack(enc))
        frames.append(enc.attitude_encode(1000, 0.01, 0.0, 1.57, 0.0, 0.0, 0.0).pack(enc))
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    gcs = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    dest = sink.getsockname()
    rx_addr = rx.getsockname()
    per_tick = []
    chunk = 200                                   # vehicles per burst: stays inside the socket buffers
    for _ in range(ticks):
        cpu = 0.0
        for start in range(0, vehicles, chunk):
            stop = min(start + chunk, vehicles)
            for f in frames[2 * start:2 * stop]:
                tx.sendto(f, rx_addr)
            c0 = time.process_time()
            got = 0
            while got < 2 * (stop - start):
                try:
                    data = rx.recv(65535)
                except BlockingIOError:
                    continue
                got += 1
                for m in parser.parse_buffer(data) or ():
                    m.get_type(), m.get_srcSystem()       # touch it like a consumer would
            for k in range(start, stop):
                msg = gcs.set_position_target_local_ned_encode(0, k % 250 + 1, 1, mavlink.MAV_FRAME_LOCAL_NED,
                                                               2503, 0.0, 0.0, 0.0, 3.0, 4.0, 0.0, 0.0, 0.0, 0.0,
                                                               0.5, 0.0)
                rx.sendto(msg.pack(gcs), dest)
            cpu += time.process_time() - c0
            sink.setblocking(False)
            try:
                while True:
                    sink.recv(65535)
            except BlockingIOError:
                pass
        per_tick.append(cpu / vehicles * 1e6)
    per_tick.sort()
    best = per_tick[: max(1, len(per_tick) // 2)]
    for s in (rx, sink, tx):
        s.close()
    return sum(best) / len(best)


def main():
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--vehicles", type=int, default=1000)
    a.add_argument("--ticks", type=int, default=50)
    args = a.parse_args()
    us = floor_us(args.vehicles, args.ticks)
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]} (shared machine)")
    print(f"pymavlink floor: {us:.1f} us per vehicle per tick -> {1e6 / (us * 10):.0f} vehicles at 10 Hz on one core")


if __name__ == "__main__":
    main()
