import csv

import pytest

from conftest import CONFIGS
from gcs import cli
from gcs.guidance.control import Scheme
from gcs.study import report
from gcs.study import sweep as study


def sweep(out, *extra):
    assert cli.main(["sweep", "--out", str(out), "--configs-dir", str(CONFIGS), *extra]) == 0
    return out / "summary.csv"


def test_resumed_sweep_redoes_nothing_and_reproduces_a_fresh_one_byte_for_byte(tmp_path):
    narrow = ["--scenarios", "scenario1", "--schemes", "free-leader", "--sizes", "3,4", "--jobs", "1"]
    sweep(tmp_path / "a", *narrow, "--seeds", "1")
    first = tmp_path / "a" / "runs" / "scenario1-free-leader-n03-s00" / "metrics.json"
    stamp = first.stat().st_mtime_ns
    resumed = sweep(tmp_path / "a", *narrow, "--seeds", "2")
    assert first.stat().st_mtime_ns == stamp                       # finished runs are not flown again
    fresh = sweep(tmp_path / "b", *narrow, "--seeds", "2", "--jobs", "2")
    assert resumed.read_bytes() == fresh.read_bytes()
    with open(fresh, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["vehicles"], r["seed"]) for r in rows] == [("3", "0"), ("3", "1"), ("4", "0"), ("4", "1")]
    assert (tmp_path / "b" / "figures" / "scenario1_distances.png").exists()
    assert not list((tmp_path / "b" / "runs").glob("*.partial"))


@pytest.mark.slow
def test_reduced_paper_sweep_keeps_every_requirement(tmp_path):
    """Issue gate: 4 scenarios x 3 schemes x sizes 3, 7 and 20 x 2 seeds, judged over summary.csv as counts (the
    runs are chaotic: which seeds are late differs between CPUs, the safety filter's guarantees do not)."""
    rows = report.load_summary(sweep(tmp_path, "--sizes", "3,7,20", "--seeds", "2"))
    assert len(rows) == 72
    assert sum(r["d_min"] <= 10.0 for r in rows) == 0                          # 0 of 72 closer than d_safety
    assert sum(r["min_obstacle_clearance_m"] <= 0.0 for r in rows) == 0        # 0 of 72 inside an obstacle
    assert sum(r["filter_boxed_in_vehicle_steps"] for r in rows) == 0
    # docs/results.md, claim "arrival": a settled no-leader mesh flies at V_min (Eq. 9 has no target
    # term), slower than scenario 4's moving target; so it arrives only while still converging.
    late = {(r["scenario"], r["scheme"], r["vehicles"]) for r in rows if not r["arrived"]}
    assert late <= {("scenario4", "no-leader", 3.0)}


def test_large_batches_split_evenly_and_every_run_is_planned_once(tmp_path):
    batches = study.plan(tmp_path, [CONFIGS / "scenario1.yaml", CONFIGS / "scenario2.yaml"], [Scheme.NO_LEADER],
                         [50, 200], range(10))
    for n in (50, 200):
        mine = [b for b in batches if b.vehicles == n]
        assert all(n * len(b.runs) <= study.BATCH_VEHICLES_MAX for b in mine)
        assert max(len(b.runs) for b in mine) - min(len(b.runs) for b in mine) <= 1
        assert sorted(r for b in mine for r in b.runs) == sorted(
            (str(CONFIGS / f"scenario{i}.yaml"), k) for i in (1, 2) for k in range(10))
