import csv
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import CONFIGS, SCENARIOS
from gcs import cli, scenario
from gcs.study import metrics, runlog, simulate
from gcs.guidance.control import Scheme


def read_trajectory(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    ids = np.array([int(r["id"]) for r in rows])
    n = ids.max()
    xy = np.array([[float(r["x"]), float(r["y"])] for r in rows]).reshape(-1, n, 2)
    return rows, t.reshape(-1, n)[:, 0], xy


def test_run_directory_contract_and_same_seed_same_files(tmp_path, scenario1_path):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert cli.main(["simulate", "--config", str(scenario1_path), "--scheme", "fixed-leader",
                         "--vehicles", "5", "--seed", "3", "--out", str(out)]) == 0
        runs.append(out)
    for f in ("trajectory.csv", "metrics.json", "scenario.yaml"):
        assert (runs[0] / f).read_bytes() == (runs[1] / f).read_bytes()
    assert (runs[0] / "trajectories.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows, t, xy = read_trajectory(runs[0] / "trajectory.csv")
    assert list(rows[0]) == ["t", "id", "x", "y", "psi", "v", "role", "neighbors"]
    assert [r["role"] for r in rows[:5]] == ["leader"] + ["follower"] * 4   # vehicle 1 leads
    assert rows[0]["neighbors"] == "" and rows[1]["neighbors"] != ""
    assert all(0 <= float(r["psi"]) < 2 * np.pi for r in rows)
    m = json.loads((runs[0] / "metrics.json").read_text())
    for key in ("scenario", "scheme", "vehicles", "seed", "d_min", "d_max", "d_mean", "packing_density",
                "min_obstacle_clearance_m", "arrived", "t_arrival_s"):
        assert key in m
    assert set(m["packing_density"]) == {"min", "mean", "max"}
    assert (m["vehicles"], m["seed"], m["scheme"]) == (5, 3, "fixed-leader")


def test_resolved_scenario_repeats_the_run(tmp_path, scenario1_path):
    first = tmp_path / "first"
    cli.main(["simulate", "--config", str(scenario1_path), "--vehicles", "4", "--seed", "2", "--out", str(first),
              "--no-figure"])
    again = tmp_path / "again"
    cli.main(["simulate", "--config", str(first / "scenario.yaml"), "--vehicles", "4", "--seed", "2",
              "--out", str(again), "--no-figure"])
    assert (first / "trajectory.csv").read_bytes() == (again / "trajectory.csv").read_bytes()


def test_batched_runs_match_single_runs(scenario1_path):
    s = scenario.load(scenario1_path)
    batch = simulate.fly_batch(s, Scheme.NO_LEADER, 5, [0, 1, 2])
    for seed, flight in zip([0, 1, 2], batch):
        single = simulate.fly(s, Scheme.NO_LEADER, 5, seed)
        np.testing.assert_allclose(flight.position_m, single.position_m, atol=1e-9)
        assert flight.t_arrival_s == single.t_arrival_s


def test_runs_of_different_scenarios_in_one_batch_match_single_runs_exactly():
    """Sweep batching: 9 and 3 obstacles (padded), a fixed and a moving target, arrival radius 50 and 100 m."""
    runs = [(scenario.load(SCENARIOS[2]), 0), (scenario.load(SCENARIOS[3]), 1)]
    for (s, seed), flight in zip(runs, simulate.fly_runs(runs, Scheme.FREE_LEADER, 3)):
        single = simulate.fly(s, Scheme.FREE_LEADER, 3, seed)
        for name in ("t_s", "position_m", "heading_rad", "speed_m_s", "neighbors", "leader", "target_m"):
            np.testing.assert_array_equal(getattr(flight, name), getattr(single, name))
        assert (flight.arrived, flight.t_arrival_s) == (single.arrived, single.t_arrival_s)
    with pytest.raises(ValueError):
        simulate.fly_runs([runs[0], (scenario.as_written(runs[1][0]), 1)], Scheme.FREE_LEADER, 3)


def test_trajectory_rows_are_pythons_formatting_byte_for_byte():
    """The vectorised writer against f"{v:.3f}" etc., on ties, near-ties, −0, tiny negatives and wide ranges."""
    rng = np.random.default_rng(0)
    special = np.array([0.0, -0.0, 0.0005, -0.0005, 0.125, 2.675, -1e-9, 0.000005, 999.9995, 0.5, 2.5, 1e11])
    t_len, n = 400, 4
    for values in (rng.uniform(-2000, 2000, (t_len, n, 4)), rng.choice(special, (t_len, n, 4)),
                   rng.integers(-10**6, 10**6, (t_len, n, 4)) / 1000 + 0.0005,
                   rng.integers(-10**6, 10**6, (t_len, n, 4)) / 10**5 + 0.000005,
                   10 ** rng.uniform(-8, 11, (t_len, n, 4)) * rng.choice([-1, 1], (t_len, n, 4)),
                   np.full((t_len, n, 4), np.nan)):
        flight = simulate.Flight(np.arange(t_len) * 0.1, values[..., :2], values[..., 2], values[..., 3],
                                 rng.integers(-1, n, (t_len, n, 2)), rng.random((t_len, n)) < 0.3,
                                 np.zeros((t_len, n)), np.zeros((t_len, 2)), False, None)
        labels = runlog._neighbor_labels(n)[flight.neighbors[..., 0] + 1, flight.neighbors[..., 1] + 1].ravel()
        role = np.where(flight.leader, "leader", "follower").ravel()
        expected = "".join(f"{t:.2f},{i},{x:.3f},{y:.3f},{psi:.5f},{v:.3f},{r},{s}\n" for t, i, x, y, psi, v, r, s in zip(
            np.repeat(flight.t_s, n).tolist(), np.tile(np.arange(1, n + 1), t_len).tolist(),
            values[..., 0].ravel().tolist(), values[..., 1].ravel().tolist(), values[..., 2].ravel().tolist(),
            values[..., 3].ravel().tolist(), role.tolist(), labels.tolist()))
        assert runlog._trajectory_rows(flight) == expected


def test_as_written_switches_every_departure_off_and_records_it(tmp_path, scenario1_path):
    out = tmp_path / "literal"
    assert cli.main(["simulate", "--config", str(scenario1_path), "--vehicles", "3", "--as-written",
                     "--out", str(out), "--no-figure"]) == 0
    p = scenario.load(out / "scenario.yaml").parameters
    assert (p.topology_two_neighbours, p.avoid_distance_m, p.obstacles_all_around, p.obstacle_slowdown,
            p.vehicles_closing_only, p.obstacle_pairs) == (False, None, False, False, False, False)
    assert scenario.load(scenario1_path).parameters.vehicles_closing_only      # the file keeps them on


@pytest.mark.slow
def test_a_hundred_vehicles_arrive_apart_and_clear_of_obstacles(scenario1_path):
    """Scale (issue 'a thousand aircraft'): scenario 1, free leader, N = 100 — the k-d tree path."""
    s = scenario.load(scenario1_path)
    flight = simulate.fly(s, Scheme.FREE_LEADER, 100, 0)
    d_min, _ = metrics.pair_extremes(flight.position_m)
    obstacles = s.obstacle_arrays
    assert flight.arrived
    assert d_min.min() > s.parameters.d_safety_m
    assert metrics.obstacle_clearance(flight.position_m, *obstacles).min() > 0.0


def test_in_the_pocket_obstacle_pairs_lead_every_run_out_where_the_single_threat_escape_enters_obstacles():
    """configs/pocket.yaml: two circles against scenario 1's first obstacle (as a silent vehicle's keep-out
    can lie). With obstacle_pairs every run of 6 seeds arrives without entering an obstacle (measured clearance
    ≥ 5.8 m over 10 seeds); with it off (the paper's single nearest threat) runs enter an obstacle or never
    arrive (9 of 10 seeds, all of the 3 flown here; in the sweep, 32–36 of 60 runs per scheme entered)."""
    s = scenario.load(CONFIGS / "pocket.yaml")
    s = dataclasses.replace(s, arrival=dataclasses.replace(s.arrival, time_limit_s=300.0))   # they arrive < 200 s
    single = dataclasses.replace(s, parameters=dataclasses.replace(s.parameters, obstacle_pairs=False))
    ob = s.obstacle_arrays

    def failures(sc, seeds):
        flights = simulate.fly_batch(sc, Scheme.FREE_LEADER, 5, range(seeds))
        return sum(not f.arrived or metrics.obstacle_clearance(f.position_m, ob.center_m, ob.radius_m).min() <= 0
                   for f in flights)
    assert failures(s, 6) == 0
    assert failures(single, 3) >= 2


def test_out_onto_a_file_exits_2_with_one_line_and_flies_nothing(scenario1_path, tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("mine")
    assert cli.main(["simulate", "--config", str(scenario1_path), "--vehicles", "3", "--out", str(blocker)]) == 2
    assert cli.main(["simulate", "--config", str(scenario1_path), "--vehicles", "3",
                     "--out", str(blocker / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("gcs-swarm simulate: error: --out ") for line in err), err
    assert blocker.read_text() == "mine"


@pytest.mark.parametrize("argv", [["simulate", "--vehicles", "2", "--out", "run"], ["check", "--vehicles", "1"],
                                  ["sweep", "--sizes", "3,2", "--out", "sweep"]])
def test_fewer_than_the_smallest_mesh_exits_2_in_one_line_naming_the_minimum(scenario1_path, tmp_path, argv):
    p = subprocess.run([sys.executable, "-m", "gcs", *argv, "--config", str(scenario1_path)], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "must be >= 3 (the smallest triangular mesh)" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and not list(tmp_path.iterdir())


def test_simulate_ends_with_one_verdict_line_naming_its_files(scenario1_path, tmp_path):
    p = subprocess.run([sys.executable, "-m", "gcs", "simulate", "--config", str(scenario1_path), "--vehicles", "3",
                        "--out", str(tmp_path / "run"), "--no-figure"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    (line,) = p.stdout.strip().splitlines()
    assert line.startswith("gcs-swarm simulate: arrived at t = ") and "rules kept (d_min" in line, line
    assert line.endswith("/: metrics.json, scenario.yaml, trajectory.csv"), line
