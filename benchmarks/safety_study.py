"""Issue 16's safety sets, judged from each run's recorded trajectory.csv: separation violations (a pair at
most d_safety apart), obstacle entries (a vehicle's clearance from an obstacle surface < 0), fence exits
(outside the keep-in polygon) and late runs (the swarm centroid never within the arrival radius), per set,
scheme and swarm size.

    python benchmarks/safety_study.py --out runs/safety --jobs 2           # all three sets (~1,400 runs)
    python benchmarks/safety_study.py --sets fields,large --quick          # a reduced check
    python benchmarks/safety_study.py --as-written --out runs/safety-literal

Each set is one ``gcs-swarm sweep`` in OUT/<set>/ (resumable: a second call flies only what is missing):
- paper:  the paper sweep, configs/scenario1-4 x sizes 3-20 x three schemes x seeds 0-9 (720 runs);
- fields: 70 random fields of scenario 1 (``--random-fields 70 --field-seed 0``) x N = 7, 20, 50 x three
  schemes x seed 0 (630 runs);
- large:  configs/scenario1-4 x N = 50, 100, 200 x three schemes x seeds 0-1 (72 runs).
--quick: paper sizes 3, 20 and seeds 0-1 (48 runs); fields 4 x N = 7, 20 (24); large N = 50, seed 0 (12).
--as-written flies every set with the scenario files' named departures off (``gcs-swarm sweep --as-written``).
Writes OUT/safety.md (the table, also printed) and OUT/safety_runs.csv (one row per run); every finished run
in OUT/<set>/runs/ is judged.
"""
import argparse
import csv
import multiprocessing
import re
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gcs import cli, scenario
from gcs.guidance import geofence
from gcs.guidance.control import Scheme
from gcs.study import metrics

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCENARIOS = [str(CONFIGS / f"scenario{i}.yaml") for i in range(1, 5)]
RUN_NAME = re.compile(r"^(?P<scenario>.+)-(?P<scheme>{})-n(?P<vehicles>\d+)-s(?P<seed>\d+)$".format(
    "|".join(s.value for s in Scheme)))
FIELDS = ("set", "scenario", "scheme", "vehicles", "seed", "d_min_m", "min_obstacle_clearance_m",
          "min_fence_clearance_m", "arrived", "separation_violation", "obstacle_entry", "fence_exit", "late")


def sweep_arguments(name: str, quick: bool, field_seed: int) -> list[str]:
    """``gcs-swarm sweep`` arguments of one set (the module docstring)."""
    if name == "paper":
        return ["--configs", *SCENARIOS] + (["--sizes", "3,20", "--seeds", "2"] if quick else [])
    if name == "fields":
        return ["--random-fields", "4" if quick else "70", "--field-seed", str(field_seed),
                "--config", SCENARIOS[0], "--sizes", "7,20" if quick else "7,20,50", "--seeds", "1"]
    return ["--configs", *SCENARIOS, "--sizes", "50" if quick else "50,100,200", "--seeds", "1" if quick else "2"]


SETS = ("paper", "fields", "large")


def judge(job) -> dict:
    """One run directory judged from its trajectory.csv and scenario.yaml alone (the run directory contract)."""
    set_name, run = job
    label = RUN_NAME.match(run.name)
    s = scenario.load(run / "scenario.yaml")
    data = np.loadtxt(run / "trajectory.csv", delimiter=",", skiprows=1, usecols=(0, 1, 2, 3), ndmin=2)
    n = int(data[:, 1].max())
    rows = data.reshape(-1, n, 4)
    if not (rows[:, :, 1] == np.arange(1, n + 1)).all():
        raise ValueError(f"{run}: trajectory.csv is not one row per vehicle 1..{n} per step")
    t, pos = rows[:, 0, 0], rows[:, :, 2:4]
    d_min = float(np.nanmin(metrics.pair_extremes(pos)[0])) if n > 1 else float("inf")
    obstacles = s.obstacle_arrays
    clearance = float(metrics.obstacle_clearance(pos, obstacles.center_m, obstacles.radius_m).min())
    fence = s.fence
    fence_clearance = float("inf") if fence is None else float(geofence.signed_distance_m(pos, fence.polygon_m).min())
    miss = np.linalg.norm(pos.mean(axis=1) - s.target.position_at(t), axis=-1)
    arrived = bool((miss <= s.arrival.radius_m).any())
    return {"set": set_name, "scenario": label["scenario"], "scheme": label["scheme"],
            "vehicles": n, "seed": int(label["seed"]), "d_min_m": round(d_min, 3),
            "min_obstacle_clearance_m": round(clearance, 3), "min_fence_clearance_m": round(fence_clearance, 3),
            "arrived": arrived, "separation_violation": d_min <= s.parameters.d_safety_m,
            "obstacle_entry": clearance < 0, "fence_exit": fence_clearance < 0, "late": not arrived}


def table(rows, seconds: dict) -> str:
    """Markdown: per set, scheme and N the runs that break each requirement, and the closest calls."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["set"], r["scheme"], r["vehicles"])].append(r)
        groups[(r["set"], "all", 0)].append(r)
    order = {name: k for k, name in enumerate(SETS)}
    schemes = {s.value: k for k, s in enumerate(Scheme)} | {"all": len(Scheme)}
    lines = ["| set | scheme | N | runs | separation violations | obstacle entries | fence exits | late | "
             "smallest d_min (m) | smallest obstacle clearance (m) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (name, scheme, n), g in sorted(groups.items(), key=lambda kv: (order[kv[0][0]], schemes[kv[0][1]], kv[0][2])):
        counts = [sum(r[k] for r in g) for k in ("separation_violation", "obstacle_entry", "fence_exit", "late")]
        closest = [min(r[k] for r in g) for k in ("d_min_m", "min_obstacle_clearance_m")]
        cells = [name, f"**{scheme}**" if scheme == "all" else scheme, "all" if scheme == "all" else str(n),
                 str(len(g)), *map(str, counts), *(f"{x:.2f}" for x in closest)]
        lines.append("| " + " | ".join(cells) + " |")
    flown = ", ".join(f"{name} {s:.0f} s" for name, s in seconds.items())
    return "\n".join(lines) + f"\n\nWall clock of the sweeps this call (resumed runs are not flown again): {flown}.\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="default runs/safety[-as-written][-quick]; OUT/<set> should hold one plan's runs")
    parser.add_argument("--sets", default=",".join(SETS), help="comma-separated: " + ", ".join(SETS))
    parser.add_argument("--jobs", type=int, default=2, help="processes for the sweeps and the judging")
    parser.add_argument("--quick", action="store_true", help="reduced sets (module docstring)")
    parser.add_argument("--as-written", action="store_true", help="the scenario files' named departures off")
    parser.add_argument("--field-seed", type=int, default=0)
    args = parser.parse_args(argv)
    sets = [x for x in args.sets.split(",") if x]
    unknown = set(sets) - set(SETS)
    if unknown or not sets or args.jobs < 1:
        parser.error(f"--sets must name some of {', '.join(SETS)}" if unknown or not sets else "--jobs must be >= 1")
    out = args.out or ROOT / "runs" / ("safety" + "-as-written" * args.as_written + "-quick" * args.quick)
    seconds = {}
    for name in sets:
        start = time.monotonic()
        code = cli.main(["sweep", "--out", str(out / name), "--jobs", str(args.jobs),
                         *(["--as-written"] if args.as_written else []),
                         *sweep_arguments(name, args.quick, args.field_seed)])
        if code:
            return code
        seconds[name] = time.monotonic() - start
    jobs = [(name, run) for name in sets for run in sorted((out / name / "runs").iterdir())
            if RUN_NAME.match(run.name) and (run / "metrics.json").exists()]
    with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
        rows = list(tqdm(pool.imap(judge, jobs, chunksize=4), total=len(jobs), unit="run", desc="judge"))
    with open(out / "safety_runs.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    text = table(rows, seconds)
    (out / "safety.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
