"""Random obstacle fields (gcs/study/fields.py) and ``gcs-swarm sweep --random-fields``."""
import csv
import importlib.util
import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import CONFIGS, ROOT, SCENARIOS
from gcs import cli, scenario
from gcs.study import fields
from gcs.guidance import geofence

SCENARIO1 = scenario.load(SCENARIOS[0])


def _flyable(f, o: fields.FieldOptions, base) -> None:
    """Every rule of the fields' docstring, checked independently (math.dist, plain floats)."""
    slack = 1e-9
    assert (f.parameters, f.start, f.target, f.arrival, f.geofence) == (
        base.parameters, base.start, base.target, base.arrival, base.geofence)
    assert o.count[0] <= len(f.obstacles) <= o.count[1]
    disc_m = base.start.spacing_m * math.sqrt(o.vehicles / math.pi)
    for ob in f.obstacles:
        assert o.radius_m[0] <= ob.radius_m <= o.radius_m[1]
        assert math.dist(ob.center_m, f.start.center_m) - ob.radius_m >= disc_m + o.start_clearance_m - slack
        assert math.dist(ob.center_m, f.target.position_m) - ob.radius_m >= o.target_clearance_m - slack
        if f.geofence is not None:
            assert geofence.inside(np.array(ob.center_m), f.fence.polygon_m)
    for a, b in itertools.combinations(f.obstacles, 2):
        d = math.dist(a.center_m, b.center_m)
        overlap = abs(a.radius_m - b.radius_m) < d <= a.radius_m + b.radius_m
        assert overlap or d - a.radius_m - b.radius_m >= o.min_gap_m - slack, (a, b)


@pytest.mark.parametrize("config, options", [
    ("scenario1", fields.FieldOptions()),
    ("scenario1", fields.FieldOptions(count=(8, 12), radius_m=(5.0, 40.0), min_gap_m=80.0, start_clearance_m=0.0,
                                      target_clearance_m=150.0, half_width_m=150.0, vehicles=200)),
    ("scenario4", fields.FieldOptions(count=(1, 4))),      # a moving target: its t = 0 position
    ("geofence", fields.FieldOptions(half_width_m=600.0)),  # centres drawn outside the fence are refused
])
def test_every_field_keeps_its_rules_and_the_start_places_the_largest_swarm(config, options):
    base = scenario.load(CONFIGS / f"{config}.yaml")
    resolved = fields.resolve(options, base)
    made = fields.generate(base, 40, seed=5, options=options)
    assert [f.name for f in made] == [f"field{i:03d}" for i in range(40)]
    for f in made:
        _flyable(f, resolved, base)
    counts = {len(f.obstacles) for f in made}
    assert len(counts) > 1                                  # the count is drawn, not fixed
    state = scenario.start_state(made[0], resolved.vehicles, 0)
    clearance = np.linalg.norm(state.position_m[:, None] - made[0].obstacle_arrays.center_m, axis=-1)
    assert (clearance > made[0].obstacle_arrays.radius_m).all()


def test_defaults_are_the_issue_example_on_scenario1():
    o = fields.resolve(fields.FieldOptions(), SCENARIO1)
    assert (o.count, o.radius_m, o.vehicles) == ((3, 9), (10.0, 90.0), 50)
    assert (o.min_gap_m, o.start_clearance_m, o.target_clearance_m) == (50.0, 50.0, 100.0)
    assert o.half_width_m == pytest.approx(0.25 * math.dist((150, 150), (850, 850)))


def test_same_seed_same_fields_whatever_k_other_seed_other_fields():
    a = fields.generate(SCENARIO1, 6, seed=3)
    assert a == fields.generate(SCENARIO1, 6, seed=3)
    assert fields.generate(SCENARIO1, 2, seed=3) == a[:2]
    assert all(x.obstacles != y.obstacles for x, y in zip(a, fields.generate(SCENARIO1, 6, seed=4)))


def test_same_seed_same_field_files_with_numpy_simd_limited():
    """Another CPU: the same files with numpy's AVX-512 (and wider) code paths switched off."""
    code = ("from gcs import scenario; from gcs.study import fields; "
            "s = scenario.load('configs/scenario1.yaml'); "
            "print(''.join(scenario.to_yaml(f) for f in fields.generate(s, 8, 11)), end='')")
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR")
    limited = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                             check=True, timeout=60).stdout
    assert limited == "".join(scenario.to_yaml(f) for f in fields.generate(SCENARIO1, 8, 11))


def _safety_study():
    spec = importlib.util.spec_from_file_location("safety_study", ROOT / "benchmarks" / "safety_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _sweep(out, *extra) -> int:
    try:
        return cli.main(["sweep", "--out", str(out), "--config", str(SCENARIOS[0]), *extra])
    except SystemExit as exc:           # argparse's own refusal of a malformed value
        return exc.code


@pytest.mark.parametrize("args, flag", [
    (["--random-fields", "0"], "--random-fields"),
    (["--random-fields", "2", "--field-seed", "-1"], "--field-seed"),
    (["--random-fields", "2", "--field-obstacles", "9-3"], "--field-obstacles"),
    (["--random-fields", "2", "--field-obstacles", "three"], "--field-obstacles"),
    (["--random-fields", "2", "--field-radius", "0-90"], "--field-radius"),
    (["--random-fields", "2", "--field-radius", "10-inf"], "--field-radius"),
    (["--random-fields", "2", "--field-gap", "-1"], "--field-gap"),
    (["--random-fields", "2", "--field-start-clearance", "nan"], "--field-start-clearance"),
    (["--random-fields", "2", "--field-target-clearance", "-5"], "--field-target-clearance"),
    (["--random-fields", "2", "--field-half-width", "-5"], "--field-half-width"),
    (["--random-fields", "2", "--sizes", "3,20", "--field-vehicles", "10"], "--field-vehicles"),   # < 20
    (["--random-fields", "2", "--field-radius", "500"], "--field-obstacles"),          # no room: impossible
    (["--random-fields", "2", "--scenarios", "scenario1"], "--random-fields"),
    (["--sizes", "3,x"], "--sizes"),
    (["--schemes", "free-leader,best-leader"], "--schemes"),
    (["--seeds", "0"], "--seeds"),
])
def test_bad_field_and_sweep_options_exit_2_naming_the_option(tmp_path, capsys, args, flag):
    small = ["--sizes", "3", "--schemes", "free-leader", "--seeds", "1", "--jobs", "1"]     # should it fly
    assert _sweep(tmp_path, *small, *args) == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_random_field_sweep_end_to_end_resumes_and_each_run_repeats_from_its_field_file(tmp_path):
    narrow = ["--random-fields", "2", "--field-seed", "9", "--schemes", "free-leader", "--sizes", "3",
              "--seeds", "1", "--jobs", "1"]
    assert _sweep(tmp_path, *narrow) == 0
    with open(tmp_path / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["scenario"], r["scheme"], r["vehicles"]) for r in rows] == [
        ("field000", "free-leader", "3"), ("field001", "free-leader", "3")]
    assert "field001" in (tmp_path / "tables.md").read_text()
    assert (tmp_path / "figures" / "field001_distances.png").exists()
    run = tmp_path / "runs" / "field001-free-leader-n03-s00"
    stamp = (run / "metrics.json").stat().st_mtime_ns
    assert _sweep(tmp_path, *narrow) == 0                                        # resumed: nothing flown again
    assert (run / "metrics.json").stat().st_mtime_ns == stamp
    again = tmp_path / "again"
    assert cli.main(["simulate", "--config", str(tmp_path / "fields" / "field001.yaml"), "--scheme", "free-leader",
                     "--vehicles", "3", "--seed", "0", "--out", str(again), "--no-figure"]) == 0
    assert (again / "trajectory.csv").read_bytes() == (run / "trajectory.csv").read_bytes()
    study = _safety_study()                       # the issue-16 judge reads the same run from its files alone
    verdict, recorded = study.judge(("fields", run)), json.loads((run / "metrics.json").read_text())
    assert verdict["d_min_m"] == pytest.approx(recorded["d_min"], abs=2e-3)          # the CSV keeps mm
    assert verdict["min_obstacle_clearance_m"] == pytest.approx(recorded["min_obstacle_clearance_m"], abs=2e-3)
    assert (verdict["arrived"], verdict["scenario"], verdict["vehicles"]) == (recorded["arrived"], "field001", 3)
    other = narrow[:3] + ["10"] + narrow[4:]
    assert _sweep(tmp_path, *other) == 2                         # another seed's fields: refused, not mixed
