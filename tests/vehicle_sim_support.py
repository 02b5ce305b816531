"""Helpers for the vehicle_sim integration tests: a simulator subprocess and a pymavlink UDP client.

Every wait is bounded; times that matter are read from the vehicles' own time_boot_ms (simulated time),
never from the wall clock.
"""
import json
import math
import os
import select
import subprocess
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "scenario1.yaml")
SPEEDUP = 10.0


def sim_command(*args):
    return [sys.executable, "-m", "vehicle_sim", "--config", CONFIG, *map(str, args)]


def start_process(args, timeout_s=20.0):
    """Start ``python -m vehicle_sim`` and wait for its READY line (JSON); returns (process, ready)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(sim_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            cwd=ROOT)
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    if not ready:
        stop_process(proc)
        raise AssertionError("simulator did not become ready")
    line = proc.stdout.readline()
    if not line:
        err = proc.stderr.read().decode()
        stop_process(proc)
        raise AssertionError(f"simulator exited: {err}")
    return proc, json.loads(line)


def stop_process(proc, timeout_s=10.0):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)
    for f in (proc.stdout, proc.stderr):
        if f:
            f.close()
    return proc.returncode


class Sim:
    """A simulator with all vehicles on one udpout link to a pymavlink ``udpin`` client."""

    def __init__(self, flavour, vehicles=3, *extra, speedup=SPEEDUP, boot_s=0):
        """boot_s: the firmware's boot shortened to this (--boot-s; 0: booted at once, for the tests of
        everything after the boot; None: the firmware's own)."""
        self.client = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        port = self.client.port.getsockname()[1]
        self.speedup = speedup
        self.proc, self.ready = start_process(["--flavour", flavour, "--vehicles", vehicles, "--seed", 0,
                                               "--speedup", speedup, "--connect", f"udpout:127.0.0.1:{port}",
                                               *(() if boot_s is None else ("--boot-s", boot_s)), *extra])
        self.mav = self.client.mav
        self.last_boot_ms = {}
        self.backlog = []          # messages that arrived while a command waited for its ACK
        if self.client.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is None:   # learn the peer
            self.close()
            raise AssertionError("no heartbeat from the simulator")

    def close(self):
        code = stop_process(self.proc)
        self.client.close()
        return code

    # --- receiving ---
    def wall_s(self, sim_s):
        return sim_s / self.speedup * 3.0 + 1.5          # generous: the machine may be loaded

    def recv(self, msg_type, sysid=None, cond=lambda m: True, sim_s=10.0, stash=False):
        """First message of msg_type (a name or list) from sysid satisfying cond, else None."""
        types = {msg_type} if isinstance(msg_type, str) else set(msg_type)

        def wanted(m):
            return m.get_type() in types and (sysid is None or m.get_srcSystem() == sysid) and cond(m)

        backlog, self.backlog = self.backlog, []      # only the first look after a command may use it
        for m in backlog:
            if wanted(m):
                return m
        collected = []                                # what arrives meanwhile, if stash
        deadline = time.monotonic() + self.wall_s(sim_s)
        while time.monotonic() < deadline:
            m = self.client.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            if wanted(m):
                self.backlog = collected[-500:]
                return m
            if stash and m.get_type() not in ("HEARTBEAT", "BAD_DATA"):
                collected.append(m)
        return None

    def heartbeat(self, sysid, cond=lambda m: True, sim_s=10.0):
        return self.recv("HEARTBEAT", sysid, lambda m: m.get_srcComponent() == 1 and cond(m), sim_s)

    def drain(self):
        self.backlog = []
        while self.client.recv_match(blocking=False) is not None:
            pass

    # --- commands ---
    def command(self, sysid, cmd, *params, is_int=False, frame=0, sim_s=2.0):
        """Send COMMAND_LONG (or COMMAND_INT: params are p1..p4, x, y, z) and return its ACK's result."""
        p = list(params) + [0.0] * (7 - len(params))
        self.backlog = []                 # only what arrives while this command waits may be kept
        for attempt in range(3):
            if is_int:
                self.mav.command_int_send(sysid, 1, frame, cmd, attempt, 0, *p[:4], int(p[4]), int(p[5]), p[6])
            else:
                self.mav.command_long_send(sysid, 1, cmd, attempt, *p)
            ack = self.recv("COMMAND_ACK", sysid, lambda m: m.command == cmd, sim_s, stash=True)
            if ack is not None:
                return ack.result
        return None

    def set_mode(self, sysid, custom_mode):
        self.mav.set_mode_send(sysid, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def until_accepted(self, sysid, cmd, *params, sim_s=20.0):
        """Repeat a command (e.g. while the position estimate settles) until ACCEPTED; the last result."""
        deadline = time.monotonic() + self.wall_s(sim_s)
        result = None
        while time.monotonic() < deadline:
            result = self.command(sysid, cmd, *params)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return result
            time.sleep(0.1)
        return result

    def arm(self, sysid, sim_s=20.0):
        """Arm as soon as the pre-arm checks pass; returns the final result."""
        return self.until_accepted(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, sim_s=sim_s)

    def stream(self, sysid, msg_id, hz):
        return self.command(sysid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    def position(self, sysid, sim_s=5.0):
        return self.recv("GLOBAL_POSITION_INT", sysid, sim_s=sim_s)

    def wait_until(self, sysid, msg_type, cond, sim_s):
        return self.recv(msg_type, sysid, cond, sim_s)

    def set_param(self, sysid, name, value, sim_s=5.0):
        """PARAM_SET, and the PARAM_VALUE that answers it (None if none came)."""
        self.mav.param_set_send(sysid, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
        return self.recv("PARAM_VALUE", sysid, lambda m: m.param_id == name, sim_s)

    def param(self, sysid, name, sim_s=5.0):
        self.mav.param_request_read_send(sysid, 1, name.encode(), -1)
        return self.recv("PARAM_VALUE", sysid, lambda m: m.param_id == name, sim_s)


def speed_m_s(gpi):
    return math.hypot(gpi.vx, gpi.vy) / 100.0
