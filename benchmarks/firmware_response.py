"""Real ArduPilot SITL and vehicle_sim answering the same scripted setpoints: speed and course vs time per
phase (docs/vehicle_sim_response.png) and the figures the trace-replay test judges, as a markdown table.

    PYTHONPATH=. python benchmarks/firmware_response.py [--out docs/vehicle_sim_response.png]
"""
import argparse
import sys
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import firmware_traces as ft  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def panel(ax, runs, key, phases, ylabel, unwrap=False):
    t0 = runs[0][1]["t_s"][runs[0][1]["phase"] == next(iter(phases))][0]
    for label, trace, style in runs:
        m = np.isin(trace["phase"], list(phases))
        y = trace[key][m]
        if key == "course_deg":           # unwrapped, or within [-90, 270); no course below 1 m/s
            y = np.degrees(np.unwrap(np.radians(y))) if unwrap else (y + 90.0) % 360.0 - 90.0
            y[trace["speed"][m] < 1.0] = np.nan
        ax.plot(trace["t_s"][m] - t0, y, style, label=label, lw=1.2)
    for name, start, _ in ft.phase_times(runs[0][1], phases):
        ax.axvline(start - t0, color="0.8", lw=0.8)
        ax.text(start - t0 + 0.3, 0.97, name, transform=ax.get_xaxis_transform(), va="top", fontsize=7)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def table(figures):
    keys = list(figures[0][1])
    out = ["| figure | " + " | ".join(name for name, _ in figures) + " |",
           "|---|" + "---|" * len(figures)]
    out += [f"| {k} | " + " | ".join(f"{f[k]:.2f}" for _, f in figures) + " |" for k in keys]
    return "\n".join(out)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=str(ROOT / "docs" / "vehicle_sim_response.png"))
    a = p.parse_args()
    copter, plane = ft.load(ft.COPTER_TRACE), ft.load(ft.PLANE_TRACE)
    copter_runs = [("ArduCopter SITL", copter, "k-"),
                   ("vehicle_sim arducopter", ft.replay_copter("arducopter"), "C0--"),
                   ("vehicle_sim px4 (defaults)", ft.replay_copter("px4"), "C2:")]
    plane_runs = [("ArduPlane SITL", plane, "k-"), ("vehicle_sim arduplane", ft.replay_plane(), "C1--")]
    fig, axes = plt.subplots(4, 1, figsize=(10, 11))
    panel(axes[0], copter_runs, "speed", ft.COPTER_PHASES, "copter ground speed (m/s)")
    panel(axes[1], copter_runs, "course_deg", ft.COPTER_PHASES, "copter course (deg)")
    panel(axes[2], plane_runs, "airspeed", ft.PLANE_PHASES, "plane airspeed (m/s)")
    panel(axes[3], plane_runs, "course_deg", ft.PLANE_PHASES, "plane course (deg, unwrapped)", unwrap=True)
    for ax in axes:
        ax.legend(fontsize=7, loc="lower right")
    axes[1].set_xlabel("s since the first velocity step")
    axes[3].set_xlabel("s since the first heading step")
    fig.suptitle("The same setpoints answered by ArduPilot SITL 4.7 and by vehicle_sim (firmware defaults)")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(table([(label, ft.copter_figures(tr)) for label, tr, _ in copter_runs]))
    print()
    print(table([(label, ft.plane_figures(tr)) for label, tr, _ in plane_runs]))


if __name__ == "__main__":
    main()
