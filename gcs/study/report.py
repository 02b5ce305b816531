"""The study's figures and tables from a sweep directory (paper Figs. 8/9, 13/16/19/22, 14/17/20/23)."""
import csv
import json
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..guidance.control import Scheme  # noqa: E402

SCHEMES = [s.value for s in Scheme]
COLORS = dict(zip(SCHEMES, ("tab:blue", "tab:orange", "tab:green")))


def load_summary(path) -> list[dict]:
    def value(v):
        if v in ("True", "False"):
            return v == "True"
        try:
            return float(v) if v != "" else None
        except ValueError:
            return v
    with open(path, newline="", encoding="utf-8") as f:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _groups(rows, *keys):
    out = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def _finite(rows, key):
    return np.array([r[key] for r in rows if r.get(key) is not None], dtype=float)


def distances_figure(rows, scenario, path, d_desired_m, d_safety_m):
    """d_mean (mean over seeds), d_min (smallest), d_max (largest) against swarm size, per scheme."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    for ax, scheme in zip(axes, SCHEMES):
        by_n = _groups([r for r in rows if r["scenario"] == scenario and r["scheme"] == scheme], "vehicles")
        sizes = sorted(n for (n,) in by_n)
        if not sizes:
            continue
        ax.plot(sizes, [_finite(by_n[(n,)], "d_mean").mean() for n in sizes], "o-", label="d_mean")
        ax.plot(sizes, [_finite(by_n[(n,)], "d_min").min() for n in sizes], "v-", label="d_min (smallest run)")
        ax.plot(sizes, [_finite(by_n[(n,)], "d_max").max() for n in sizes], "^-", label="d_max (largest run)")
        ax.axhline(d_desired_m, color="k", ls=":", lw=1, label="d̄")
        ax.axhline(d_safety_m, color="tab:red", ls="--", lw=1, label="d_safety")
        ax.set_yscale("log")
        ax.set_title(scheme)
        ax.set_xlabel("vehicles")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("distance (m)")
    drawn = [ax for ax in axes if ax.lines]
    if drawn:
        drawn[-1].legend(fontsize=8)
    fig.suptitle(f"{scenario}: d_mean, d_min, d_max over all seeds")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def packing_figure(rows, scenario, path):
    """Packing density per size and scheme: bar = mean over seeds, whiskers = smallest min, largest max."""
    fig, ax = plt.subplots(figsize=(8, 4))
    sizes = sorted({r["vehicles"] for r in rows if r["scenario"] == scenario})
    width = 0.8 / len(SCHEMES)
    for k, scheme in enumerate(SCHEMES):
        g = _groups([r for r in rows if r["scenario"] == scenario and r["scheme"] == scheme], "vehicles")
        present = [n for n in sizes if (n,) in g]
        mean = np.array([_finite(g[(n,)], "packing_density_mean").mean() for n in present])
        low = np.array([_finite(g[(n,)], "packing_density_min").min() for n in present])
        high = np.array([_finite(g[(n,)], "packing_density_max").max() for n in present])
        x = np.array([sizes.index(n) for n in present]) + (k - 1) * width
        ax.bar(x, mean, width, color=COLORS[scheme], label=scheme,
               yerr=np.vstack((mean - low, high - mean)), capsize=3)
    ax.set_xticks(range(len(sizes)), [str(int(n)) for n in sizes])
    ax.set_xlabel("vehicles")
    ax.set_ylabel("packing density")
    ax.axhline(np.pi / np.sqrt(12), color="k", ls=":", lw=1, label="hexagonal π/√12")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario}: packing density (bars: min–max over the flights)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def vehicle1_figure(run_dirs: dict, path, d_desired_m):
    """Figs. 8/9 for one run per scheme: distance from vehicle 1 to each other vehicle (solid while a
    neighbour of vehicle 1, dashed otherwise) and d_mean(t) against d̄."""
    from .metrics import d_mean
    fig, axes = plt.subplots(2, len(run_dirs), figsize=(5 * len(run_dirs), 7), squeeze=False)
    for col, (scheme, run) in enumerate(run_dirs.items()):
        with open(Path(run) / "trajectory.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        n = max(int(r["id"]) for r in rows)
        t = np.array([float(r["t"]) for r in rows[::n]])
        xy = np.array([[float(r["x"]), float(r["y"])] for r in rows]).reshape(-1, n, 2)
        nb = np.full((len(t), n, 2), -1)
        for k, r in enumerate(rows):
            ids = [int(x) - 1 for x in r["neighbors"].split(";") if x]
            nb[k // n, k % n, :len(ids)] = ids
        ax = axes[0, col]
        for j in range(1, n):
            d = np.linalg.norm(xy[:, j] - xy[:, 0], axis=-1)
            linked = (nb[:, 0] == j).any(axis=-1)
            line, = ax.plot(t, np.where(linked, d, np.nan), lw=1)
            ax.plot(t, np.where(linked, np.nan, d), lw=0.8, ls="--", color=line.get_color())
        ax.axhline(d_desired_m, color="tab:red", ls=":")
        ax.set_title(f"{scheme}: distance from vehicle 1")
        ax.set_ylabel("m")
        axes[1, col].plot(t, d_mean(xy, nb), color="k", lw=1, label="d_mean(t)")
        axes[1, col].axhline(d_desired_m, color="tab:red", ls=":", label="d̄")
        axes[1, col].set_xlabel("t (s)")
        axes[1, col].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def claims(rows, d_safety_m: float = 10.0) -> dict:
    """The numbers behind each of the paper's five claims (paper-notes), per scenario and scheme."""
    table = {}
    for (scenario, scheme), g in sorted(_groups(rows, "scenario", "scheme").items()):
        table.setdefault(scenario, {})[scheme] = {
            "runs": len(g),
            "arrived": sum(bool(r["arrived"]) for r in g),
            "separation_violations": sum(r["d_min"] is not None and r["d_min"] <= d_safety_m for r in g),
            "obstacle_entries": sum(r["min_obstacle_clearance_m"] < 0 for r in g),
            "d_min_smallest": float(_finite(g, "d_min").min()),
            "d_mean": float(_finite(g, "d_mean").mean()),
            "d_mean_near_obstacles": float(_finite(g, "d_mean_near_obstacles").mean()),
            "d_mean_clear_of_obstacles": float(_finite(g, "d_mean_clear_of_obstacles").mean()),
            "packing_density_mean": float(_finite(g, "packing_density_mean").mean()),
            "mean_abs_turn_rate_deg_s": float(_finite(g, "mean_abs_turn_rate_deg_s").mean()),
            "subswarms_final_mean": float(_finite(g, "subswarms_final").mean()),
            "t_arrival_s_mean": float(_finite(g, "t_arrival_s").mean()) if _finite(g, "t_arrival_s").size else None,
        }
    return table


def markdown(table) -> str:
    cols = ("runs", "arrived", "separation_violations", "obstacle_entries", "d_min_smallest", "d_mean",
            "d_mean_near_obstacles", "d_mean_clear_of_obstacles", "packing_density_mean",
            "mean_abs_turn_rate_deg_s", "subswarms_final_mean", "t_arrival_s_mean")
    head = "| scenario | scheme | " + " | ".join(cols) + " |\n|" + "---|" * (len(cols) + 2) + "\n"
    body = ""
    for scenario, schemes in table.items():
        for scheme, m in schemes.items():
            cells = [f"{m[c]:.2f}" if isinstance(m[c], float) else str(m[c]) for c in cols]
            body += f"| {scenario} | {scheme} | " + " | ".join(cells) + " |\n"
    return head + body


def claim_measures(rows) -> str:
    """Per-size detail behind claims 3 (packing order) and 5 (sub-swarms with many aircraft), as markdown."""
    lines = ["| scenario | vehicles | packing density mean: fixed / free / no leader | order | "
             "sub-swarms at the end (mean): fixed / free / no leader |", "|---|---|---|---|---|"]
    for (scenario, n), g in sorted(_groups(rows, "scenario", "vehicles").items()):
        by = _groups(g, "scheme")
        pd = [_finite(by[(s,)], "packing_density_mean").mean() if (s,) in by else np.nan for s in SCHEMES]
        sub = [_finite(by[(s,)], "subswarms_final").mean() if (s,) in by else np.nan for s in SCHEMES]
        order = " > ".join(SCHEMES[i].split("-")[0] for i in np.argsort(pd)[::-1])
        lines.append(f"| {scenario} | {int(n)} | {pd[0]:.2f} / {pd[1]:.2f} / {pd[2]:.2f} | {order} | "
                     f"{sub[0]:.1f} / {sub[1]:.1f} / {sub[2]:.1f} |")
    return "\n".join(lines) + "\n"


def failures(rows, d_safety_m: float = 10.0) -> list[dict]:
    return [r for r in rows if not r["arrived"] or (r["d_min"] is not None and r["d_min"] <= d_safety_m)
            or r["min_obstacle_clearance_m"] < 0]


def _draw(job) -> None:
    """One figure job of ``write``: (figure function, its arguments)."""
    figure, args = job
    figure(*args)


def write(sweep_dir, d_desired_m=50.0, d_safety_m=10.0, example_vehicles=10, example_seed=0, map=map) -> Path:
    """figures/, claims.json, tables.md in the sweep directory; ``map`` draws the figures (e.g. a process
    pool's ``imap_unordered``, one figure per task)."""
    sweep_dir = Path(sweep_dir)
    rows = load_summary(sweep_dir / "summary.csv")
    figures = sweep_dir / "figures"
    figures.mkdir(exist_ok=True)
    jobs = []
    for scenario in sorted({r["scenario"] for r in rows}):
        jobs.append((distances_figure, (rows, scenario, figures / f"{scenario}_distances.png", d_desired_m, d_safety_m)))
        jobs.append((packing_figure, (rows, scenario, figures / f"{scenario}_packing.png")))
        runs = {s: sweep_dir / "runs" / f"{scenario}-{s}-n{example_vehicles:02d}-s{example_seed:02d}" for s in SCHEMES}
        runs = {s: d for s, d in runs.items() if (d / "trajectory.csv").exists()}
        if runs:
            jobs.append((vehicle1_figure, (runs, figures / f"{scenario}_n{example_vehicles}_vehicle1.png", d_desired_m)))
    jobs.sort(key=lambda job: job[0] is not vehicle1_figure)          # the slowest (it reads runs) first
    for _ in map(_draw, jobs):
        pass
    table = claims(rows, d_safety_m)
    (sweep_dir / "claims.json").write_text(json.dumps(table, indent=2) + "\n")
    bad = failures(rows, d_safety_m)
    listing = "".join(f"| {r['scenario']} | {r['scheme']} | {int(r['vehicles'])} | {int(r['seed'])} | {r['arrived']} | "
                      f"{r['d_min']} | {r['min_obstacle_clearance_m']} |\n" for r in bad)
    (sweep_dir / "tables.md").write_text(
        markdown(table) + "\n" + claim_measures(rows) + f"\n{len(bad)} of {len(rows)} runs fail a requirement:\n\n"
        "| scenario | scheme | vehicles | seed | arrived | d_min | min_obstacle_clearance_m |\n|---|---|---|---|---|---|---|\n"
        + listing)
    return sweep_dir / "tables.md"
