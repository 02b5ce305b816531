"""MAVProxy (from PyPI) as a real ground station: it sees the N vehicles on one link, switches one to
GUIDED and arms it; a pymavlink client on MAVProxy's --out confirms what the vehicle reports."""
import os
import select
import shutil
import subprocess
import sys
import time

import pytest

from vehicle_sim_support import mavlink, mavutil, start_process, stop_process

pytest.importorskip("MAVProxy")
N, TARGET = 4, 3


class Console:
    """MAVProxy's stdin/stdout, read with bounded waits."""

    def __init__(self, proc):
        self.proc, self.text = proc, ""

    def send(self, line):
        self.proc.stdin.write((line + "\n").encode())
        self.proc.stdin.flush()

    def wait_for(self, needle, timeout_s=20.0, start=0):
        deadline = time.monotonic() + timeout_s
        while needle not in self.text[start:]:
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None:
                return False
            ready, _, _ = select.select([self.proc.stdout], [], [], min(left, 0.2))
            if ready:
                self.text += os.read(self.proc.stdout.fileno(), 65536).decode(errors="replace")
        return True

    def until(self, command, needle, tries=10, timeout_s=3.0):
        for _ in range(tries):
            mark = len(self.text)
            self.send(command)
            if self.wait_for(needle, timeout_s, start=mark):
                return True
        return False


def free_udp_port():
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_mavproxy_sees_the_swarm_switches_one_to_guided_and_arms_it(tmp_path):
    script = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable) + os.pathsep + os.environ["PATH"])
    if script is None:
        pytest.skip("mavproxy.py not installed")
    gcs_port = free_udp_port()
    watcher = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=254)
    watch_port = watcher.port.getsockname()[1]
    mavproxy = subprocess.Popen(
        [sys.executable, script, f"--master=udpin:127.0.0.1:{gcs_port}", f"--out=udpout:127.0.0.1:{watch_port}",
         "--default-modules=link,cmdlong,mode,arm,param,misc", f"--state-basedir={tmp_path}", "--aircraft=vsim"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=tmp_path)
    sim, _ = start_process(["--flavour", "arducopter", "--vehicles", N, "--speedup", 5,
                            "--connect", f"udpout:127.0.0.1:{gcs_port}"])
    console = Console(mavproxy)
    try:
        for sysid in range(1, N + 1):
            assert console.wait_for(f"Detected vehicle {sysid}:1"), console.text
        console.send(f"vehicle {TARGET}")
        assert console.wait_for(f"Set vehicle {TARGET}"), console.text
        assert console.until("mode GUIDED", "Mode GUIDED"), console.text
        assert console.until("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED"), console.text
        deadline = time.monotonic() + 15
        seen = None
        while time.monotonic() < deadline:
            hb = watcher.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcSystem() == TARGET and hb.get_srcComponent() == 1:
                seen = hb
                if hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                    break
        assert seen is not None and seen.custom_mode == 4
        assert seen.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        stop_process(sim)
        watcher.close()
        if mavproxy.poll() is None:
            mavproxy.terminate()
            try:
                mavproxy.wait(10)
            except subprocess.TimeoutExpired:
                mavproxy.kill()
                mavproxy.wait(10)
        for f in (mavproxy.stdin, mavproxy.stdout):
            f.close()
