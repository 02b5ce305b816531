"""The paper's study (Sec. 6): scenarios × sizes × schemes × seeds, in parallel, resumable.

Runs of one (scheme, size) fly as one batch across seeds and scenarios (those whose parameters, time limit and
fence agree: ``simulate.batchable``), split where it would hold more than BATCH_VEHICLES_MAX vehicles;
batches spread over processes.
Each run is a directory in the contract of ``gcs-swarm simulate``; ``summary.csv`` gathers them.
"""
import contextlib
import csv
import json
import multiprocessing
import os
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from . import report, runlog, simulate
from .. import scenario
from ..guidance.control import Scheme

SIZES = (3, 4, 5, 7, 10, 20)
SEEDS = 10
BATCH_VEHICLES_MAX = 1_000   # vehicles flown in one batch (memory: ~0.3 MB per vehicle over a 600 s flight)
SUMMARY_FIELDS = ("scenario", "scheme", "vehicles", "seed", "arrived", "t_arrival_s", "duration_s",
                  "d_min", "d_max", "d_mean", "d_mean_near_obstacles", "d_mean_clear_of_obstacles",
                  "packing_density_min", "packing_density_mean",
                  "packing_density_max", "min_obstacle_clearance_m", "mean_abs_turn_rate_deg_s", "subswarms_final",
                  "filter_changed_fraction", "filter_boxed_in_vehicle_steps")


@dataclass(frozen=True)
class Batch:
    runs: tuple[tuple[str, int], ...]     # (scenario file, seed)
    scheme: Scheme
    vehicles: int
    as_written: bool = False


def _load(config, as_written: bool) -> scenario.Scenario:
    s = scenario.load(config)
    return scenario.as_written(s) if as_written else s


def run_dir(out: Path, name: str, scheme: Scheme, vehicles: int, seed: int) -> Path:
    return out / "runs" / f"{name}-{scheme.value}-n{vehicles:02d}-s{seed:02d}"


def plan(out: Path, configs, schemes, sizes, seeds, as_written: bool = False) -> list[Batch]:
    """The batches still to fly: a run whose metrics.json exists is done (resume)."""
    groups: list[list[tuple[str, scenario.Scenario]]] = []      # scenarios that can fly side by side
    for config in configs:
        s = _load(config, as_written)
        group = next((g for g in groups if simulate.batchable(g[0][1], s)), None)
        if group is None:
            groups.append([])
            group = groups[-1]
        group.append((str(config), s))
    batches = []
    for group in groups:
        for scheme in schemes:
            for n in sizes:
                todo = [(config, k) for config, s in group for k in seeds
                        if not (run_dir(out, s.name, scheme, n, k) / "metrics.json").exists()]
                parts = min(len(todo), -(-n * len(todo) // BATCH_VEHICLES_MAX))     # as even as they come
                batches += [Batch(tuple(todo[i::parts]), scheme, n, as_written) for i in range(parts)]
    return sorted(batches, key=lambda b: -b.vehicles * len(b.runs))   # longest first, for balance


def fly(job: tuple[Path, Batch, bool]) -> int:
    out, batch, figure = job
    loaded = {config: _load(config, batch.as_written) for config in dict.fromkeys(c for c, _ in batch.runs)}
    runs = [(loaded[config], seed) for config, seed in batch.runs]
    for (s, seed), flight in zip(runs, simulate.fly_runs(runs, batch.scheme, batch.vehicles)):
        final = run_dir(out, s.name, batch.scheme, batch.vehicles, seed)
        partial = final.with_name(final.name + ".partial")
        runlog.write_run(partial, flight, s, batch.scheme, seed, figure=figure)
        if not final.exists():
            os.replace(partial, final)
    return len(batch.runs)


def summarize(out: Path) -> Path:
    """summary.csv: one row per finished run, sorted, every metric; the same runs give the same bytes."""
    rows = []
    for metrics_file in sorted((out / "runs").glob("*/metrics.json")):
        m = json.loads(metrics_file.read_text())
        density = m.pop("packing_density")
        m.update({f"packing_density_{k}": v for k, v in density.items()})
        m.update({f"filter_{k}": v for k, v in (m.pop("safety_filter", None) or {}).items()})
        rows.append({k: m.get(k) for k in SUMMARY_FIELDS})
    rows.sort(key=lambda r: (r["scenario"], r["scheme"], r["vehicles"], r["seed"]))
    path = out / "summary.csv"
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, SUMMARY_FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)
    return path


def sweep(out, configs, schemes=tuple(Scheme), sizes=SIZES, seeds=range(SEEDS), jobs=None,
          figures: bool = False, progress: bool = True, as_written: bool = False) -> Path:
    """Fly every missing run, then write summary.csv and the report (figures/, tables.md, claims.json)."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    batches = plan(out, configs, schemes, sizes, list(seeds), as_written)
    total = sum(len(b.runs) for b in batches)
    jobs = jobs or os.cpu_count() or 1
    p = scenario.load(configs[0]).parameters
    with contextlib.ExitStack() as stack:
        pool = None if jobs == 1 else stack.enter_context(multiprocessing.get_context("spawn").Pool(jobs))
        spread = map if pool is None else pool.imap_unordered
        with tqdm(total=total, unit="run", disable=not progress or total == 0, desc="sweep") as bar:
            for done in spread(fly, [(out, b, figures) for b in batches]):
                bar.update(done)
        summary = summarize(out)
        report.write(out, p.d_desired_m, p.d_safety_m, map=spread)     # the figures in the same processes
    return summary
