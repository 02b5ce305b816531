"""A flight that broke a rule says so (issue 15, item 5): ``gcs.live.rules.judge`` over a flight record names
each rule broken with its worst figure, who and when; the live bridge turns that into exit 3 and its last
line. Records built by hand (the rule is geometry), a real offline flight that keeps every rule, and a live
flight whose bridge sees a vehicle inside an obstacle."""
import json

import numpy as np
import pytest
import yaml

from bridge_harness import ROOT, free_port, start_bridge, start_sim, wait_exit
from gcs import scenario
from gcs.guidance.control import Scheme
from gcs.live import rules
from gcs.study import metrics, simulate

from conftest import CONFIGS

SHORT = ROOT / "configs" / "short.yaml"
GEOFENCE = scenario.load(CONFIGS / "geofence.yaml")     # obstacle 1 at (330, 390) r 60; fence 0..885 m square


def record(position_m, dt_s=0.1) -> simulate.Flight:
    p = np.asarray(position_m, dtype=float)
    t, n = p.shape[:2]
    zeros = np.zeros((t, n))
    return simulate.Flight(np.arange(t) * dt_s, p, zeros, zeros + 5.0, np.full((t, n, 2), -1), zeros.astype(bool),
                           zeros, np.zeros((t, 2)), True, t * dt_s)


def clean():
    """Three vehicles flying east abreast, 40 m apart, far from the obstacles and inside the fence."""
    x = 100.0 + 5.0 * np.arange(20)[:, None]
    return np.stack([np.broadcast_to(x, (20, 3)), np.broadcast_to([[100.0, 140.0, 180.0]], (20, 3))], axis=-1)


def test_a_clean_record_keeps_every_rule_and_gives_the_worst_figures():
    v = rules.judge(record(clean()), GEOFENCE, [1, 2, 3])
    assert v.broken == ()
    assert v.figures == "d_min 40.0 m, obstacle clearance 189.6 m, fence clearance 100.0 m", v.figures


def test_each_broken_rule_is_named_with_its_worst_figure_who_and_when():
    p = clean()
    p[7, 2] = p[7, 1] + [0.0, 4.0]          # sysid 7 comes within 4 m of sysid 5 at t = 0.7 s
    p[12, 0] = [330.0, 332.0]               # sysid 3: 2 m inside obstacle 1 at t = 1.2 s
    p[15, 1] = [-3.0, 140.0]                # sysid 5: 3 m outside the fence at t = 1.5 s
    v = rules.judge(record(p), GEOFENCE, [3, 5, 7])
    assert v.broken == ("separation 4.0 m < d_safety 10 m (vehicles 5 and 7 at t = 0.7 s)",
                        "vehicle 3 2.0 m inside obstacle 1 at t = 1.2 s",
                        "vehicle 5 3.0 m outside the fence at t = 1.5 s"), v.broken


def test_a_vehicle_never_heard_neither_breaks_nor_hides_a_rule():
    p = np.concatenate([clean(), np.full((20, 1, 2), np.nan)], axis=1)
    assert rules.judge(record(p), GEOFENCE, [1, 2, 3, 4]).broken == ()
    p[5, 1] = p[5, 0] + [3.0, 0.0]
    assert rules.judge(record(p), GEOFENCE, [1, 2, 3, 4]).broken[0].startswith("separation 3.0 m < d_safety")


def test_a_stale_vehicles_last_sample_is_not_judged_as_where_it_is():
    """A silent vehicle's row holds its last sample while the guidance avoids where it may have flown since:
    another passing that point is no broken rule, judged while its telemetry was current it is."""
    p = clean()
    p[8:, 1] = p[7, 1]                       # sysid 5 silent from t = 0.8 s: its last sample held
    p[12, 0] = p[7, 1] + [0.0, -4.0]         # sysid 3 passes 4 m from that point at t = 1.2 s
    known = np.ones((20, 3), dtype=bool)
    known[8:, 1] = False
    assert rules.judge(record(p), GEOFENCE, [3, 5, 7], known).broken == ()
    p[6, 0] = p[6, 1] + [0.0, -4.0]          # ... and at t = 0.6 s, while sysid 5 was heard
    assert rules.judge(record(p), GEOFENCE, [3, 5, 7], known).broken[0].startswith("separation 4.0 m")


def test_an_offline_flight_keeps_the_rules_with_the_figures_of_its_metrics():
    s = scenario.load(CONFIGS / "short.yaml")
    flight = simulate.fly(s, Scheme.FREE_LEADER, 5, 0)
    m = metrics.summary(flight, s, Scheme.FREE_LEADER, 0)
    v = rules.judge(flight, s, [1, 2, 3, 4, 5])
    assert v.broken == ()
    assert v.figures == f"d_min {m['d_min']:.1f} m, obstacle clearance {m['min_obstacle_clearance_m']:.1f} m"


@pytest.mark.slow
def test_a_live_flight_that_broke_a_rule_exits_3_and_says_which(procs, tmp_path):
    """The bridge's scenario has a second obstacle where seed 0 starts vehicle 1 (vehicle_sim's has not): at
    the start of the formation phase the bridge's own telemetry has it inside. A 5 s time limit ends the flight."""
    s = yaml.safe_load(SHORT.read_text())
    s["obstacles"].append({"center_m": [169.5, 125.6], "radius_m": 12.0})
    s["arrival"]["time_limit_s"] = 5.0
    config = tmp_path / "obstacle_over_the_start.yaml"
    config.write_text(yaml.safe_dump(s))
    port = free_port()
    start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{port}"], 20, tmp_path / "truth.csv", vehicles=3,
              config=SHORT)
    bridge = start_bridge(procs, [f"udpout:127.0.0.1:{port}"], "free-leader", 20, tmp_path / "run", vehicles=3,
                          extra=("--no-figure",), config=config)
    assert wait_exit(bridge, 90) == 3
    last = [line for line in bridge.log_path.read_text().splitlines() if line.startswith("gcs-swarm: exit")][-1]
    assert last.startswith("gcs-swarm: exit 3: stopped: time limit") and "RULES BROKEN: vehicle " in last, last
    assert "vehicle 1 " in last and "inside obstacle 2 at t = " in last, last
    bridge_record = json.loads((tmp_path / "run" / "metrics.json").read_text())["bridge"]
    assert bridge_record["exit_code"] == 3 and "inside obstacle 2" in bridge_record["rules_broken"][0]
