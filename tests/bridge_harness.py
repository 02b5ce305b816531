"""Real-process harness for the bridge tests: vehicle_sim and gcs-swarm as separate processes over real
loopback sockets, bounded waits, cleanup by PID, and judgement from the simulator's ground truth."""
import json
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

ROOT = Path(__file__).resolve().parents[1]
SCENARIO1 = ROOT / "configs" / "scenario1.yaml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sent_by(msg, sysid: int = 1):
    """msg as if vehicle sysid (component 1) had sent it: a frame for the bridge's handlers, in process."""
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def free_tcp_ports(n: int) -> int:
    """A port p with p, p + 1, … p + n − 1 all free for TCP on loopback now (vehicle_sim --listen tcp
    --base-port p --port-step 1)."""
    for _ in range(50):
        base = free_port(socket.SOCK_STREAM)
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise AssertionError(f"no {n} consecutive free TCP ports")


class Processes:
    """Every process a test starts; ``stop_all`` ends them by PID (SIGTERM, then SIGKILL)."""

    def __init__(self, tmp: Path):
        self.tmp, self.procs = tmp, []

    def start(self, name, args, stdout=None):
        out = open(self.tmp / f"{name}.out", "w")
        p = subprocess.Popen([sys.executable, "-m", *map(str, args)], cwd=ROOT, env=ENV,
                             stdout=stdout or out, stderr=out if stdout else subprocess.STDOUT)
        p.log_path = self.tmp / f"{name}.out"
        self.procs.append(p)
        return p

    def stop_all(self):
        terminate(self.procs)
        for p in self.procs:
            if p.stdout:
                p.stdout.close()


def terminate(procs):
    """End these processes by PID: SIGTERM, then SIGKILL after 10 s (the demo's own ``stop``)."""
    from gcs.live import demo
    demo.stop(procs)


def start_sim(procs, flavour, link_args, speedup, truth, vehicles=7, seed=0, extra=(), config=SCENARIO1):
    """Start vehicle_sim; return (process, its READY line's links) after at most 30 s."""
    p = procs.start("vehicle_sim", ["vehicle_sim", "--config", config, "--vehicles", vehicles, "--seed", seed,
                                    "--flavour", flavour, *link_args, "--speedup", speedup, "--log", truth, *extra],
                    stdout=subprocess.PIPE)
    ready, _, _ = select.select([p.stdout], [], [], 30)
    assert ready, "vehicle_sim printed no READY line within 30 s"
    line = json.loads(p.stdout.readline())
    assert line["ready"], line
    return p, line["links"]


def start_bridge(procs, connects, scheme, speedup, log_dir, vehicles=7, extra=(), config=SCENARIO1):
    args = ["gcs"]
    for c in connects:
        args += ["--connect", c]
    args += ["--config", config, "--scheme", scheme, "--vehicles", vehicles, "--log", log_dir,
             "--time-scale", speedup, "--plain", *extra]
    return procs.start("gcs_swarm", args)


def wait_exit(p, timeout_s) -> int:
    try:
        return p.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"process did not end within {timeout_s} s; log:\n{p.log_path.read_text()[-3000:]}")


def wait_for_formation(bridge, timeout_s: float = 90.0) -> None:
    """Until the bridge's log says the formation phase started (it must not exit meanwhile)."""
    end = time.monotonic() + timeout_s
    while "formation phase" not in bridge.log_path.read_text():
        assert bridge.poll() is None and time.monotonic() < end, bridge.log_path.read_text()[-3000:]
        time.sleep(0.1)


def stalls(stalls_s, speedup, gap_s: float = 0.5):
    """A ``fly_faulted`` ``during``: once the formation flies, the bridge SIGSTOPped for each of ``stalls_s``
    (vehicle s), ``gap_s`` wall s apart, then let go on."""
    def during(sim, bridge, url, start):
        wait_for_formation(bridge)
        for stall_s in stalls_s:
            time.sleep(gap_s)
            bridge.send_signal(signal.SIGSTOP)
            time.sleep(stall_s / speedup)
            bridge.send_signal(signal.SIGCONT)
        return bridge
    return during


def vehicle_modes(url, sysids, timeout_s=20.0) -> dict:
    """custom_mode of each sysid as the simulator now reports it: our own connection, fresh heartbeats."""
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(url, source_system=200, source_component=191)
    modes, end, next_hb = {}, time.monotonic() + timeout_s, 0.0
    try:
        while time.monotonic() < end and set(modes) != set(sysids):
            if time.monotonic() >= next_hb:
                conn.mav.heartbeat_send(6, 8, 0, 0, 4)
                next_hb = time.monotonic() + 0.2
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcComponent() == 1 and msg.get_srcSystem() in sysids:
                modes[msg.get_srcSystem()] = msg.custom_mode
    finally:
        conn.close()
    return modes


# --- ground truth ---
def read_truth(path):
    """truth.csv → t (T,), position (T, N, 2); rows grouped by time, ids 1..N."""
    data = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=(0, 1, 2, 3))
    n = int(data[:, 1].max())
    t_len = len(data) // n
    data = data[:t_len * n].reshape(t_len, n, 4)
    return data[:, 0, 0], data[:, :, 2:4]


def read_neighbors(trajectory_csv, n, sysids=None):
    """The bridge's trajectory.csv → tick times (T,) and neighbours (T, N, 2) as 0-based sysid indices, −1 empty.
    sysids: the sysid of each of its columns (metrics.json's bridge.sysids; default 1..N): a vehicle left out
    before the formation has none."""
    sysids = list(range(1, n + 1)) if sysids is None else list(sysids)
    times, nbs = [], []
    with open(trajectory_csv) as f:
        next(f)
        for k, line in enumerate(f):
            cells = line.rstrip("\n").split(",")
            if k % len(sysids) == 0:
                times.append(float(cells[0]))
                nbs.append(np.full((n, 2), -1))
            ids = [sysids[int(x) - 1] - 1 for x in cells[7].split(";") if x]
            nbs[-1][sysids[int(cells[1]) - 1] - 1, :len(ids)] = ids
    return np.array(times), np.array(nbs)


REJOIN_S = 10.0          # after a silent vehicle is heard again, the bridge has this long to lead it clear
# The bridge judges arrival in its own frame (ArduPilot's geodesy for every flavour); vehicle_sim logs a PX4
# vehicle's truth in PX4's projection, ~1 m/km apart: one CI run's PX4 swarm stopped with the bridge's centroid
# inside the 50 m radius and the truth's at 50.27 m. The truth's arrival allows that much.
FRAME_SLACK_M = 2.0


def judge(truth_csv, run_dir, scenario, arrival_ids=None, unreachable=None, unguided_from=None):
    """Metrics from the simulator's ground truth: the formation phase starts at the vehicles' clock reading the
    bridge recorded (formation_start_boot_s); d_mean uses the neighbours the guidance chose at each tick.
    arrival_ids: the sysids whose centroid must arrive (default all; a vehicle lost for good is left out).
    unreachable: {sysid: (from, until) boot s} while a vehicle could not be commanded (silent, deaf or flown by
    its pilot, and until REJOIN_S after it obeys again): its obstacle clearance then is its own autopilot's (or
    pilot's) doing (its last command flown until its guided timeout), reported apart as ``clearance_unreachable``; d_min counts it.
    unguided_from: boot s of a killed bridge's last setpoint; from then until the restarted bridge's formation
    start nobody guided the swarm, and its separation and clearance then, its autopilots' doing, are
    reported apart (``d_min_unguided``, ``clearance_unreachable``)."""
    from gcs.study import metrics
    t, pos = read_truth(truth_csv)
    bridge = json.loads((Path(run_dir) / "metrics.json").read_text())
    run = bridge.get("bridge") or bridge["watch"]               # a bridge's run directory or a watcher's
    t0 = min(run["formation_start_boot_s"].values())
    n = pos.shape[1]
    target = scenario.target.position_at(np.maximum(t - t0, 0.0))
    cols = np.arange(n) if arrival_ids is None else np.asarray(sorted(arrival_ids)) - 1
    inside = ((np.linalg.norm(pos[:, cols].mean(axis=1) - target, axis=-1) <= scenario.arrival.radius_m + FRAME_SLACK_M)
              & (t >= t0))
    t_arrival = float(t[np.argmax(inside)] - t0) if inside.any() else None
    d_min_t, _ = metrics.pair_extremes(pos)
    blind = (t >= unguided_from) & (t < t0) if unguided_from is not None else np.zeros(t.shape, dtype=bool)
    # d_min over take-off, wait and formation up to arrival (after it, planes circle their LOITER points at
    # one altitude: see docs/bridge.md, "what is left out")
    until = t <= (t0 + t_arrival if t_arrival is not None else np.inf)
    obstacles = scenario.obstacle_arrays
    each = np.linalg.norm(pos[:, :, None, :] - obstacles.center_m, axis=-1) - obstacles.radius_m   # (T, N, M)
    each = each.min(axis=-1, initial=np.inf)
    away = np.zeros(each.shape, dtype=bool)
    for sysid, (start, end) in (unreachable or {}).items():
        away[:, sysid - 1] = (t >= start) & (t <= end + REJOIN_S)
    away |= blind[:, None]
    ticks, nbs = read_neighbors(Path(run_dir) / "trajectory.csv", n, run.get("sysids") or run["ids"])
    rows = np.clip(np.searchsorted(t, t0 + ticks), 0, len(t) - 1)
    d_mean = float(np.nanmean(metrics.d_mean(pos[rows], nbs)))
    return {"t0": t0, "t_arrival": t_arrival, "d_min": float(np.nanmin(d_min_t[until & ~blind])),
            "d_min_whole": float(np.nanmin(d_min_t[~blind])),
            "d_min_unguided": float(np.nanmin(d_min_t[blind])) if blind.any() else None,
            "clearance": float(each[~away].min(initial=np.inf)),
            "clearance_unreachable": float(each[away].min()) if away.any() else None,
            "d_mean": d_mean, "bridge": bridge}


def offline(scenario, scheme, n=7, seed=0, envelope=None, seeds=None):
    """The offline simulator's run of the same flight, on the rules a live loop flies (``formation.live``);
    ``envelope`` (metrics.json's bridge.envelope): the one the bridge flew, the tighter of the scenario's and the
    vehicles' own. With ``seeds``: a list, one summary per seed (flown as one batch)."""
    from gcs.study import formation, metrics, simulate
    from gcs.guidance.control import Scheme
    from gcs.guidance.envelope import Envelope
    scenario = formation.live(scenario)
    if envelope is not None:
        scenario = replace(scenario, parameters=scenario.parameters.within(Envelope.from_dict(envelope)))
    runs = [seed] if seeds is None else list(seeds)
    flights = simulate.fly_batch(scenario, Scheme(scheme), n, runs)
    summaries = [metrics.summary(f, scenario, Scheme(scheme), k) for f, k in zip(flights, runs)]
    return summaries[0] if seeds is None else summaries


def send_sigint_when(p, condition, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            p.send_signal(signal.SIGINT)
            return True
        assert p.poll() is None, p.log_path.read_text()[-3000:]
        time.sleep(0.1)
    return False


def fly_and_judge(procs, tmp, flavour, scheme, speedup, connects_for=None, sim_links=None, extra=(), timeout_s=150,
                  config=SCENARIO1, vehicles=7, offline_run=True):
    """One whole flight of ``config``: sim bound on loopback, bridge connected to it, bridge exit code, truth
    judgement, the offline run on the envelope the bridge flew (None without ``offline_run``), and the modes the
    simulator reports afterwards."""
    from gcs import scenario
    truth, run = tmp / "truth.csv", tmp / "run"
    if sim_links is None:
        port = free_port()
        sim_links = ["--connect", f"udpin:127.0.0.1:{port}"]
    sim, links = start_sim(procs, flavour, sim_links, speedup, truth, vehicles=vehicles, config=config)
    connects = connects_for(links) if connects_for else [f"udpout:127.0.0.1:{links[0][-1][1]}"]
    bridge = start_bridge(procs, connects, scheme, speedup, run, vehicles=vehicles, extra=extra, config=config)
    code = wait_exit(bridge, timeout_s)
    log = bridge.log_path.read_text()
    modes = {}
    for url, link in zip(connects, links) if len(connects) > 1 else [(connects[0], links[0])]:
        modes.update(vehicle_modes(url, link[:-1]))
    sim.terminate()                              # flushes and closes truth.csv
    wait_exit(sim, 20)
    s = scenario.load(config)
    live = judge(truth, run, s)
    off = offline(s, scheme, vehicles, envelope=live["bridge"]["bridge"]["envelope"]) if offline_run else None
    return code, log, live, off, modes, s


# --- fault runs: the whole flight judged, and the setpoints the bridge sent ---
def read_tlog(path, types):
    """(wall µs timestamp, message) of the given types from a bridge's flight.tlog, in order."""
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    try:
        while True:
            m = log.recv_match(type=list(types))
            if m is None:
                return out
            out.append((int(m._timestamp * 1e6), m))
    finally:
        log.close()


def setpoint_faults(tlog, scenario, bridge_sysid=254):
    """What is wrong with the velocity setpoints the bridge sent: (count, NaN/inf count, outside limits count).
    Limits: horizontal speed within [0, V_max], |vz| within the climb limit, yaw within [−π, π]."""
    from gcs.mavlink.autopilots.base import CLIMB_MAX_M_S
    sent = [m for _, m in read_tlog(tlog, ["SET_POSITION_TARGET_LOCAL_NED"]) if m.get_srcSystem() == bridge_sysid]
    values = np.array([[m.vx, m.vy, m.vz, m.yaw] for m in sent]).reshape(-1, 4)
    bad = ~np.isfinite(values).all(axis=1)
    v = np.hypot(values[:, 0], values[:, 1])
    p = scenario.parameters
    outside = ~bad & ((v > p.speed_max_m_s + 1e-3) | (np.abs(values[:, 2]) > CLIMB_MAX_M_S + 1e-3)
                      | (np.abs(values[:, 3]) > np.pi + 1e-6))
    return len(sent), int(bad.sum()), int(outside.sum())


def fly_faulted(procs, tmp, sim_extra=(), bridge_extra=(), scheme="free-leader", vehicles=5, speedup=20, seed=0,
                arrival_ids=None, during=None, killed=False, timeout_s=150, config=SCENARIO1, sim_link=None,
                bridge_url=None, flavour="arducopter", from_arming=True, bridge_urls=None, bridge_first_s=None):
    """One flight with faults: ``sim_extra`` to vehicle_sim (--loss, --silent …; their times count from each
    vehicle's first arming, or with ``from_arming`` False from boot: a link faulty from the first packet),
    ``bridge_extra`` to gcs-swarm; ``sim_link`` (vehicle_sim's link arguments) and
    ``bridge_url`` (the bridge's --connect; ``bridge_urls``: several, the k-th to vehicle k) replace the default:
    the simulator bound, the bridge sending to it; ``bridge_first_s``: the bridge starts this long (vehicle s)
    before the simulator, as a ground station powered before its aircraft;
    ``during(sim, bridge, url, start)`` may act mid-flight and return the bridge process to wait for (a
    restarted one); ``killed``: it killed the bridge (see ``judge``'s unguided_from); ``config`` the scenario
    file both processes read. Judged over the whole flight from truth.csv; the setpoints from flight.tlog."""
    from gcs import scenario
    truth, run = tmp / "truth.csv", tmp / "run"
    port = free_port()
    urls = bridge_urls or [bridge_url or f"udpout:127.0.0.1:{port}"]

    def start(name="gcs_swarm", log_dir=run):
        return start_bridge(procs, urls, scheme, speedup, log_dir, vehicles=vehicles,
                            extra=("--no-figure", "--seed", seed, *bridge_extra), config=config)

    def simulator():
        return start_sim(procs, flavour, sim_link or ["--connect", f"udpin:127.0.0.1:{port}"], speedup, truth,
                         vehicles=vehicles, seed=seed, config=config,
                         extra=(*(["--faults-from-arming"] if from_arming else []), *sim_extra))[0]

    if bridge_first_s is not None:
        bridge = start()
        time.sleep(bridge_first_s / speedup)
        sim = simulator()
    else:
        sim = simulator()
        bridge = start()
    if during is not None:
        bridge = during(sim, bridge, urls[0], start)
    code = wait_exit(bridge, timeout_s)
    log = bridge.log_path.read_text()
    modes = {}
    for k, url in enumerate(urls):
        modes.update(vehicle_modes(url, [k + 1] if len(urls) > 1 else list(range(1, vehicles + 1)), timeout_s=5.0))
    sim.terminate()                              # flushes and closes truth.csv
    wait_exit(sim, 20)
    s = scenario.load(config)
    events = fault_events(sim.log_path)
    back = {"silent": "heard", "deaf": "hears", "piloted": "handed back"}
    unreachable = {sysid: (at, events.get((sysid, back[kind]), np.inf)) for (sysid, kind), at in events.items()
                   if kind in back}
    brakes = guided_timeouts(sim.log_path)
    unguided_from = min(last for last, _ in brakes.values()) if killed and brakes else None
    result = judge(truth, run, s, arrival_ids, unreachable, unguided_from)
    sent, nan, outside = setpoint_faults(run / "flight.tlog", s)
    result.update(code=code, log=log, modes=modes, setpoints=sent, nan_setpoints=nan, outside_limits=outside,
                  d_safety=s.parameters.d_safety_m, scenario=s, run=run, truth=truth, events=events, brakes=brakes,
                  unreachable=unreachable, sim_log=sim.log_path.read_text())
    return result


def fault_events(sim_log) -> dict:
    """{(sysid, "silent" | "heard" | "deaf" | "hears" | "piloted" | "handed back" | "frozen" | "glitch" |
    "recovers"): boot time s} of the scheduled faults, from vehicle_sim's log."""
    kinds = {"falls silent": "silent", "is heard again": "heard", "goes deaf": "deaf", "hears again": "hears",
             "is flown by its pilot": "piloted", "is handed back": "handed back", "telemetry freezes": "frozen",
             "GPS glitches": "glitch", "GPS recovers": "recovers"}
    found = re.findall(rf"vehicle (\d+) ({'|'.join(kinds)}) at ([\d.]+) s", Path(sim_log).read_text())
    return {(int(sysid), kinds[kind]): float(t) for sysid, kind, t in found}


def guided_timeouts(sim_log) -> dict:
    """{sysid: (boot s of its last velocity setpoint, boot s it braked)} for the longest GUID_TIMEOUT (PX4:
    COM_OF_LOSS_T, then it holds) of each vehicle vehicle_sim logged (until its next velocity setpoint; one never
    followed by any, as at the end when the hold's mode change comes after the timeout, counts as ending where it
    braked)."""
    text = Path(sim_log).read_text()
    found = re.findall(r"vehicle (\d+): no (?:velocity )?setpoint since ([\d.]+) s \((?:GUID_TIMEOUT|COM_OF_LOSS_T)\): "
                       r"(?:brakes|holds) at ([\d.]+) s", text)
    again = {}
    for sysid, at in re.findall(r"vehicle (\d+): (?:velocity )?setpoints again at ([\d.]+) s", text):
        again.setdefault(int(sysid), []).append(float(at))
    longest = {}
    for sysid, last, at in found:
        sysid, last, at = int(sysid), float(last), float(at)
        until = next((t for t in again.get(sysid, ()) if t >= at), at)       # again at the brake: a late tick
        if until - last > longest.get(sysid, (-np.inf,))[0]:
            longest[sysid] = (until - last, last, at)
    return {sysid: (last, at) for sysid, (_, last, at) in longest.items()}


def record_run(row: dict) -> None:
    """Append row, named by the running test, to $RUN_RECORD if set (benchmarks/recorded_runs.py)."""
    record = os.environ.get("RUN_RECORD")
    if record:
        with open(record, "a") as f:
            f.write(json.dumps({"test": os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0], **row}) + "\n")


def assert_safe_and_complete(r, min_setpoints=1000, separation_until_arrival=False):
    """The issue's bar: d_min > d_safety over the whole flight (``separation_until_arrival``: up to arrival, for
    planes, which then circle their own LOITER points at one altitude), no obstacle entered by a vehicle the
    bridge could command, the mission completed (exit 0, or 3 when ``excused``, and the reachable vehicles'
    centroid at the target in the truth), every setpoint finite and within the limits."""
    summary = {k: r[k] for k in ("code", "t_arrival", "d_min", "d_min_whole", "d_min_unguided", "clearance",
                                 "clearance_unreachable", "setpoints", "nan_setpoints", "outside_limits")}
    summary["reason"] = r["bridge"]["bridge"].get("reason", "")
    summary["separation"] = r["d_min" if separation_until_arrival else "d_min_whole"]     # the one judged
    summary["left_out"] = sorted(r["bridge"]["bridge"].get("left_out", {}))
    summary["auto_disarmed"] = r["log"].count(": Auto disarmed")     # on the ground before its take-off
    summary["uncontrolled"] = r["bridge"]["bridge"].get("uncontrolled", {})   # formation s
    start = r["bridge"]["bridge"].get("formation_start_boot_s") or {}
    summary["faults_at_s"] = {f"{sysid} {kind}": round(at - start[str(sysid)], 2)     # formation s, as the spans
                              for (sysid, kind), at in r["events"].items() if str(sysid) in start}
    print("\n", summary)
    record_run({"d_safety": r["d_safety"], **summary})
    assert r["code"] == 0 or (r["code"] == 3 and excused(r)), r["log"][-3000:]
    assert r["t_arrival"] is not None, ("no arrival in the ground truth", summary)
    assert summary["separation"] > r["d_safety"], summary
    assert r["clearance"] > 0.0, ("a vehicle entered an obstacle", summary)
    assert r["setpoints"] >= min_setpoints and r["nan_setpoints"] == 0 and r["outside_limits"] == 0, summary



def excused(r) -> bool:
    """Exit 3 with every rule the bridge reports broken an obstacle entered by a vehicle while it could not be
    commanded (``judge``'s unreachable windows): a copter silenced flying at an obstacle flies on into it until
    its guided timeout. The bridge must say so; the tests judge that part apart (``clearance_unreachable``)."""
    broken = r["bridge"]["bridge"].get("rules_broken", [])
    found = [re.fullmatch(r"vehicle (\d+) [\d.]+ m inside obstacle \d+ at t = ([\d.]+) s", b) for b in broken]
    windows = r.get("unreachable", {})
    return bool(broken) and all(
        m and int(m[1]) in windows
        and windows[int(m[1])][0] <= r["t0"] + float(m[2]) <= windows[int(m[1])][1] + REJOIN_S for m in found)


# --- the flight recorder (gcs-swarm replay of a flight's own tlog) ---
REPRODUCED = re.compile(r"replay: ([\d,]+) of ([\d,]+) setpoints reproduced$")


def replay_log(tlog, out, config=SCENARIO1, extra=(), env=None):
    """gcs-swarm replay of one tlog, a process of its own (env: more variables) → (exit code, its last line, its
    stdout)."""
    p = subprocess.run([sys.executable, "-m", "gcs", "replay", str(tlog), "--config", str(config), "--out", str(out),
                        "--no-figure", *map(str, extra)], env={**ENV, **(env or {})}, capture_output=True, text=True,
                       timeout=180, cwd=ROOT)
    lines = (p.stdout + p.stderr).strip().splitlines()
    return p.returncode, lines[-1] if lines else "", p.stdout


def assert_reproduced(tlog, out, config=SCENARIO1, extra=(), env=None) -> str:
    """The replay of a flight's own log reproduces every setpoint it sent (some); its stdout."""
    code, last, stdout = replay_log(tlog, out, config, extra, env)
    m = REPRODUCED.search(last)
    assert code == 0 and m and m[1] == m[2] and m[2] != "0", last
    return stdout


# --- agents (gcs-swarm agent, one per vehicle; gcs-swarm watch) ---
def start_agent(procs, tmp, links, sysid, config, scheme, name, speedup, vehicles, extra=(), tag=""):
    """One agent for vehicle sysid on its own TCP link of ``links`` (vehicle_sim --listen tcp's READY line)."""
    host, port = dict((s, hp) for s, hp in links)[sysid]
    return procs.start(f"agent{sysid}{tag}", ["gcs", "agent", "--connect", f"tcp:{host}:{port}", "--sysid", sysid,
                                              "--vehicles", vehicles, "--config", config, "--scheme", scheme,
                                              "--swarm-name", name, "--time-scale", speedup, "--plain",
                                              "--log", tmp / f"agent{sysid}{tag}", "--link-timeout", 10, *extra])


def start_watch(procs, tmp, config, scheme, name, speedup, vehicles, tag=""):
    return procs.start(f"watch{tag}", ["gcs", "watch", "--config", config, "--scheme", scheme, "--vehicles", vehicles,
                                       "--swarm-name", name, "--time-scale", speedup, "--plain", "--no-figure",
                                       "--log", tmp / f"watch{tag}"])


def start_swarm(procs, tmp, config, scheme, speedup, vehicles, watchers=("",), extra=(), flavour="arducopter"):
    """vehicle_sim --listen tcp, the watchers, one agent per vehicle on a swarm named for tmp (no bus flag:
    they find each other by scouting) → (links, {sysid: agent}, [watchers])."""
    name = f"t{Path(tmp).name}-{os.getpid()}"
    _, links = start_sim(procs, flavour, ["--listen", "tcp", "--base-port", "0"], speedup, Path(tmp) / "truth.csv",
                         vehicles, config=config)
    watching = [start_watch(procs, tmp, config, scheme, name, speedup, vehicles, tag) for tag in watchers]
    agents = {k: start_agent(procs, tmp, links, k, config, scheme, name, speedup, vehicles, extra)
              for k in range(1, vehicles + 1)}
    return links, agents, watching, name
