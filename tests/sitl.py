"""Real ArduPilot in the loop: SITL instances of ArduCopter or ArduPlane placed at a scenario's seeded start,
one TCP port each (SERIAL0, the bridge's), and an independent recorder on each one's second serial port
(SERIAL1) writing the ground truth in truth.csv's columns, as vehicle_sim's ``--log`` does, so that
``bridge_harness.judge`` judges both alike.

Where SITL comes from: ``arducopter`` / ``arduplane`` on PATH, or in the directory ``ARDUPILOT_SITL_DIR`` names
(or its ``bin/``), with the autotest defaults files ``copter.parm`` and ``plane.parm`` (ArduPilot's
Tools/autotest/default_params/copter.parm and Tools/autotest/models/plane.parm) beside the binaries, in
``params/`` or where ``ARDUPILOT_SITL_PARAMS`` says. ``sitl_binary`` says why when something is missing.
"""
import math
import os
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

from pymavlink import mavutil

from bridge_harness import terminate

FLAVOURS = {"arducopter": ("arducopter", "+", "copter.parm"), "arduplane": ("arduplane", "plane", "plane.parm")}
PORT_STEP = 10                    # instance i: --base-port base + 10·i (SERIAL0), + 2 (SERIAL1), + 3 (SERIAL2)
TRUTH_PERIOD_S = 0.1


def sitl_binary(flavour):
    """(binary, defaults file) for a flavour, or (None, why not)."""
    name, _, parm = FLAVOURS[flavour]
    root = os.environ.get("ARDUPILOT_SITL_DIR")
    dirs = [Path(root), Path(root) / "bin"] if root else []
    binary = next((str(d / name) for d in dirs if (d / name).is_file()), None) or shutil.which(name)
    if binary is None:
        return None, f"no {name} on PATH or in ARDUPILOT_SITL_DIR (build ArduPilot SITL: README, 'Flying SITL')"
    places = [Path(os.environ["ARDUPILOT_SITL_PARAMS"])] if os.environ.get("ARDUPILOT_SITL_PARAMS") else []
    places += [Path(binary).parent, Path(binary).parent / "params", Path(binary).parent.parent / "params"]
    defaults = next((str(p / parm) for p in places if (p / parm).is_file()), None)
    if defaults is None:
        return None, f"no {parm} beside {binary} (ArduPilot's autotest defaults; or set ARDUPILOT_SITL_PARAMS)"
    return binary, defaults


def free_base_port(n: int) -> int:
    """A base port whose SERIAL0-2 ports for instances 0..n-1 are all free on loopback."""
    for _ in range(100):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1] // PORT_STEP * PORT_STEP
        if base + PORT_STEP * n + 4 > 65535:
            continue
        try:
            for port in (base + PORT_STEP * i + k for i in range(n) for k in (0, 2, 3)):
                with socket.socket() as s:
                    s.bind(("0.0.0.0", port))
            return base
        except OSError:
            continue
    raise AssertionError("no free SITL ports")


def urls(base, n):
    """The bridge's --connect for each instance (SERIAL0)."""
    return [f"tcp:127.0.0.1:{base + PORT_STEP * i}" for i in range(n)]


class Sitl:
    """n SITL instances of a flavour at the scenario's start (seed), sysids 1..n, at ``speedup``; ``urls`` for
    the bridge; ``record(path)`` starts the independent recorder; ``stop()`` ends everything by PID."""

    def __init__(self, flavour, scenario, n, seed, speedup, workdir: Path, base=None):
        from gcs import geodesy
        from gcs import scenario as scenario_mod
        binary, defaults = sitl_binary(flavour)
        assert binary is not None, defaults
        start = scenario_mod.start_state(scenario, n, seed)
        self.n, self.scenario, self.base = n, scenario, free_base_port(n) if base is None else base
        self.procs, self.stopping, self.recorder = [], threading.Event(), None
        o = scenario.origin
        for i in range(n):
            lat, lon = geodesy.ardupilot_latlon_from_ne(o.lat_deg, o.lon_deg, float(start.position_m[i, 1]),
                                                        float(start.position_m[i, 0]))
            heading = math.degrees(0.5 * math.pi - float(start.heading_rad[i])) % 360.0
            cwd = workdir / f"sitl{i}"
            cwd.mkdir(parents=True, exist_ok=True)
            log = open(cwd / "sitl.out", "w")
            self.procs.append(subprocess.Popen(
                [binary, "--model", FLAVOURS[flavour][1], "--speedup", str(speedup), "--base-port", str(self.base + PORT_STEP * i),
                 "-I", str(i), "--sysid", str(i + 1), "--defaults", defaults, "-w",
                 "--home", f"{float(lat):.7f},{float(lon):.7f},{o.alt_m:.1f},{heading:.0f}"],
                cwd=cwd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))

    @property
    def urls(self):
        return urls(self.base, self.n)

    def record(self, path: Path) -> None:
        """The recorder: each instance's SERIAL1, GLOBAL_POSITION_INT at 10 Hz, every vehicle's last position in
        the scenario's ENU frame written each TRUTH_PERIOD_S of vehicle 1's clock (t,id,x,y,psi,v), once every
        vehicle has a GPS fix (ArduPlane reports a position 16,000 km away before it)."""
        self.recorder = threading.Thread(target=self._record, args=(path,), daemon=True)
        self.recorder.start()

    def _record(self, path):
        from gcs.mavlink.telemetry import LocalFrame
        o = self.scenario.origin
        frame = LocalFrame(o.lat_deg, o.lon_deg, "ardupilot")
        conns = [self._connect(self.base + PORT_STEP * i + 2) for i in range(self.n)]
        last, fixed, asked, next_row = {}, set(), 0.0, None
        with open(path, "w") as out:
            out.write("t,id,x,y,psi,v\n")
            while not self.stopping.is_set():
                if time.monotonic() >= asked:          # until the streams run: SITL starts with them off
                    for i, c in enumerate(conns):
                        for msg_id, interval_us in ((mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5),
                                                    (mavutil.mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, 1e6)):
                            c.mav.command_long_send(i + 1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                    msg_id, interval_us, 0, 0, 0, 0, 0)
                    asked = time.monotonic() + (30.0 if len(last) == self.n else 1.0)
                for c in conns:
                    while (m := c.recv_match(type=["GLOBAL_POSITION_INT", "GPS_RAW_INT"], blocking=False)):
                        if m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3:
                            fixed.add(m.get_srcSystem())
                        elif m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() in fixed:
                            last[m.get_srcSystem()] = m
                if len(last) < self.n:
                    time.sleep(0.01)
                    continue
                t = last[1].time_boot_ms * 1e-3
                next_row = t if next_row is None else next_row
                if t >= next_row:
                    for sysid in range(1, self.n + 1):
                        m = last[sysid]
                        x, y = frame.enu(m.lat * 1e-7, m.lon * 1e-7)
                        out.write(f"{t:.2f},{sysid},{x:.3f},{y:.3f},{math.atan2(m.vx, m.vy):.4f},"
                                  f"{math.hypot(m.vx, m.vy) / 100:.3f}\n")
                    next_row += TRUTH_PERIOD_S
                time.sleep(0.005)
        for c in conns:
            c.close()

    def _connect(self, port):
        end = time.monotonic() + 120.0               # SITL opens SERIAL1 once something is on SERIAL0
        while True:
            try:
                return mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=200, source_component=191,
                                                  retries=0)
            except OSError:
                assert time.monotonic() < end, f"SITL's SERIAL1 {port} never listened"
                time.sleep(0.5)

    def stop(self):
        self.stopping.set()
        if self.recorder is not None:
            self.recorder.join(10)
        terminate(self.procs)


def fly(procs, tmp: Path, flavour, config, n, scheme="free-leader", seed=0, speedup=5, bridge_first_s=0.0,
        timeout_s=900):
    """One whole flight of the bridge against n SITL instances, started together with it (or bridge_first_s of
    vehicle time after it), judged from the recorder: ``bridge_harness.judge``'s figures, with the bridge's exit
    code and log."""
    from bridge_harness import judge, start_bridge, wait_exit
    from gcs import scenario
    s = scenario.load(config)
    run, truth, base = tmp / "run", tmp / "truth.csv", free_base_port(n)

    def bridge():
        return start_bridge(procs, urls(base, n), scheme, speedup, run, vehicles=n, config=config,
                            extra=("--wait", "300", "--no-figure", "--seed", seed))
    sitl = None
    try:
        if bridge_first_s:
            gcs = bridge()
            time.sleep(bridge_first_s / speedup)
            sitl = Sitl(flavour, s, n, seed, speedup, tmp, base)
        else:
            sitl = Sitl(flavour, s, n, seed, speedup, tmp, base)
            gcs = bridge()
        sitl.record(truth)
        code = wait_exit(gcs, timeout_s)
    finally:
        if sitl is not None:
            sitl.stop()
    return {**judge(truth, run, s), "code": code, "log": gcs.log_path.read_text(), "scenario": s, "truth": truth}
