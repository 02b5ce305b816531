"""``gcs-swarm replay`` offline: a tlog written here with pymavlink (three vehicles flying known straight lines)
replays to the run directory with the positions it was made from; bad logs exit 2 with a clear error; and
replay.html holds every vehicle and step and, opened in real headless Chromium with no network at all, moves
its time cursor with the slider."""
import json
import os
import re
import shutil
import struct
import subprocess
import tempfile

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from conftest import CONFIGS, needs_html
from gcs import cli, scenario
from gcs.guidance.control import Scheme
from gcs.mavlink.telemetry import LocalFrame
from gcs.study import replay_html, simulate

SCENARIO1 = CONFIGS / "scenario1.yaml"
START_M = np.array([[100.0, 100.0], [160.0, 100.0], [100.0, 160.0]])
VELOCITY_M_S = np.array([5.0, 3.0])                      # ENU, every vehicle
RATE_HZ, SECONDS = 10, 8


def write_tlog(path, origin=None, wall0_s=1.7e9) -> np.ndarray:
    """Three copters (sysids 1-3) at RATE_HZ for SECONDS: HEARTBEAT and GLOBAL_POSITION_INT; their ENU
    positions (T, 3, 2). origin: the (lat, lon) the positions are about (default the scenario's)."""
    s = scenario.load(SCENARIO1)
    frame = LocalFrame(*(origin or (s.origin.lat_deg, s.origin.lon_deg)))
    t = np.arange(RATE_HZ * SECONDS) / RATE_HZ
    enu = START_M[None] + t[:, None, None] * VELOCITY_M_S
    links = {i: mavlink.MAVLink(None, srcSystem=i, srcComponent=1) for i in (1, 2, 3)}
    with open(path, "wb") as f:
        for k, tk in enumerate(t):
            for i, mav in links.items():
                lat, lon = frame.latlon(enu[k, i - 1, 0], enu[k, i - 1, 1])
                msgs = [mavlink.MAVLink_global_position_int_message(
                    int(tk * 1000) + 5000, int(round(lat * 1e7)), int(round(lon * 1e7)), 630000, 30000,
                    int(VELOCITY_M_S[1] * 100), int(VELOCITY_M_S[0] * 100), 0, 5904)]
                if k % RATE_HZ == 0:
                    msgs.insert(0, mavlink.MAVLink_heartbeat_message(2, 3, 217, 4, 4, 3))
                for m in msgs:
                    f.write(struct.pack(">Q", int((wall0_s + tk) * 1e6)) + m.pack(mav))
    return enu


def run_replay(tmp_path, log, *extra):
    out = tmp_path / "out"
    return cli.main(["replay", str(log), "--config", str(SCENARIO1), "--out", str(out), *extra]), out


def test_a_log_without_our_setpoints_replays_on_a_grid_with_its_positions(tmp_path):
    log = tmp_path / "three.tlog"
    enu = write_tlog(log)
    code, out = run_replay(tmp_path, log, "--no-figure")
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["vehicles"] == 3 and m["replay"]["ticks"] == "grid every 0.1 s" and m["replay"]["setpoints"] is None
    assert abs(m["replay"]["time_scale"] - 1.0) < 1e-6
    rows = np.genfromtxt(out / "trajectory.csv", delimiter=",", skip_header=1, usecols=(0, 1, 2, 3, 5))
    xy = rows[:, 2:4].reshape(-1, 3, 2)
    assert len(xy) >= RATE_HZ * SECONDS - 2
    # each tick (a grid between the samples) holds the last position heard: one of the written ones, to the
    # 1e-7° of the wire (1 cm), the next one at each tick
    err = np.linalg.norm(xy[:, None] - enu[None], axis=-1)
    assert err.min(axis=1).max() < 0.02
    assert (np.diff(err.min(axis=2).argmin(axis=1)) == 1).all()
    assert np.allclose(rows[5:, 4], np.hypot(*VELOCITY_M_S), atol=0.01)
    d = np.linalg.norm(START_M[:, None] - START_M[None], axis=-1)
    assert abs(m["d_min"] - d[d > 0].min()) < 0.02                  # they fly in parallel
    assert m["replay"]["violations"]["separation"]["ticks"] == 0
    assert (out / "scenario.yaml").is_file()


@pytest.mark.parametrize("case, needle", [
    ("truncated", "truncated"), ("garbage", "no MAVLink message"), ("sysids", "none of the vehicles 7,8"),
    ("far", "not this scenario's frame"), ("missing", "no such file")])
def test_bad_logs_exit_2_with_a_clear_error(tmp_path, capsys, case, needle):
    log = tmp_path / "bad.tlog"
    extra = []
    if case == "far":
        write_tlog(log, origin=(51.5, -0.12))                      # the same flight about another origin
    elif case != "missing":
        write_tlog(log)
    if case == "truncated":
        log.write_bytes(log.read_bytes()[:-7])                    # cut inside the last message
    elif case == "garbage":
        log.write_bytes(b"t,id,x,y,psi,v\n" + b"0.10,1,131.215,106.209,0.75049,0.000\n" * 200)   # a CSV by mistake
    elif case == "sysids":
        extra = ["--sysids", "7,8"]
    code, out = run_replay(tmp_path, log, "--no-figure", *extra)
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "Traceback" not in err, err
    assert not (out / "metrics.json").exists()


def test_a_truncated_log_replays_when_allowed(tmp_path):
    log = tmp_path / "cut.tlog"
    write_tlog(log)
    log.write_bytes(log.read_bytes()[:-7])
    code, out = run_replay(tmp_path, log, "--no-figure", "--allow-truncated")
    assert code == 0 and (out / "trajectory.csv").is_file()


def page_data(html: str) -> dict:
    return json.loads(re.search(r"const R = (\{.*?\});\n", html).group(1))


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """A short offline flight (scenario 1, 4 vehicles, cut at 60 s) and its replay.html."""
    s = scenario.load(SCENARIO1)
    flight = simulate.fly(s, Scheme.FREE_LEADER, 4, 0)
    k = int(60 / s.parameters.dt_s)
    flight = simulate.Flight(*(getattr(flight, f)[:k] if isinstance(getattr(flight, f), np.ndarray) else
                               getattr(flight, f) for f in simulate.Flight.__dataclass_fields__))
    path = tmp_path_factory.mktemp("html") / "replay.html"
    replay_html.write(path, flight, s, "test")
    return flight, path


@needs_html
def test_replay_html_holds_every_vehicle_and_step_and_needs_no_network(flown):
    flight, path = flown
    html = path.read_text()
    data = page_data(html)
    t_len, n = flight.position_m.shape[:2]
    assert data["n"] == n and np.allclose(data["t"], flight.t_s, atol=1e-3)
    xy = np.array(data["xy"]).reshape(t_len, n, 2)
    assert np.abs(xy - flight.position_m).max() <= 0.005
    assert np.array_equal(np.array(data["nb"]).reshape(t_len, n, 2), flight.neighbors)
    assert np.array_equal(np.array(data["leader"]).reshape(t_len, n).astype(bool), flight.leader)
    assert not re.search(r"<script[^>]+src=", html) and "plotly" in html.lower()
    for i in range(1, n + 1):
        assert f'"vehicle {i}"' in html


def test_a_long_flight_is_thinned_for_the_file_keeping_the_last_step():
    keep = replay_html.thinned(replay_html.MAX_STEPS * 3 + 5)
    assert len(keep) <= replay_html.MAX_STEPS + 1 and keep[0] == 0 and keep[-1] == replay_html.MAX_STEPS * 3 + 4
    assert np.array_equal(replay_html.thinned(50), np.arange(50))


def chromium_dom(path, step: int) -> str:
    """The page's DOM after it opened at #step=K (its script moves the slider there, as a drag would), in
    headless Chromium with no network: its own empty network namespace where unshare can make one."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed (.ci/run installs it)")
    with tempfile.TemporaryDirectory() as profile:
        cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={profile}", "--window-size=1200,1000", "--virtual-time-budget=5000", "--dump-dom",
               f"file://{path}#step={step}"]
        if shutil.which("unshare") and os.geteuid() == 0:
            cmd = ["unshare", "-n", *cmd]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def svg_of(dom: str, uid: str) -> str:
    start = dom.index(f'class="trace scatter trace{uid}"')
    return dom[start:dom.index("</g></g>", start)]


@needs_html
def test_the_slider_moves_the_time_cursor_in_a_real_browser(flown):
    """One page load at #step=K: the vehicles are drawn where they were at step K (the map is an equal-aspect
    affine image of the flight's positions at K, not at 0) and the time cursor stands at t[K] on the axis the
    d_min curve spans (its ends are t[0] and t[-1])."""
    flight, path = flown
    k = len(flight.t_s) // 2
    dom = chromium_dom(path, k)
    assert f'data-step="{k}"' in dom and f"t = {flight.t_s[k]:.1f} s" in dom
    drawn = np.array([[float(v) for v in p.split(",")] for p in
                      re.findall(r'class="point"[^>]*transform="translate\(([^)]+)\)"', svg_of(dom, "vehicles"))])
    assert drawn.shape == (flight.position_m.shape[1], 2)

    def misfit(xy):          # px = a·x + b, py = −a·y + c (north up, one scale): residual in pixels
        a = np.column_stack((np.concatenate((xy[:, 0], -xy[:, 1])), np.repeat([[1, 0], [0, 1]], len(xy), axis=0)))
        sol, *_ = np.linalg.lstsq(a, drawn.T.ravel(), rcond=None)
        return np.abs(a @ sol - drawn.T.ravel()).max()

    assert misfit(flight.position_m[k]) < 1.0 < misfit(flight.position_m[0])
    curve = re.search(r' d="M([-\d.]+),[-\d.]+(.*?)"', svg_of(dom, "d_min"))
    x_first, x_last = float(curve.group(1)), float(re.findall(r"[ML]([-\d.]+),", curve.group(2))[-1])
    cursor_x = float(re.search(r' d="M([-\d.]+),', svg_of(dom, "cursor")).group(1))
    expected = x_first + (flight.t_s[k] - flight.t_s[0]) / (flight.t_s[-1] - flight.t_s[0]) * (x_last - x_first)
    assert abs(cursor_x - expected) < 1.0
    assert re.search(r' d="M', svg_of(dom, "links"))            # the mesh at that step is drawn
