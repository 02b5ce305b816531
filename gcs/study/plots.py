"""Figures in the style of the paper: trajectories with the mesh at intervals (Fig. 7)."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..scenario import Scenario  # noqa: E402


def trajectories(flight, s: Scenario, path, title: str = "", marker_every_s: float = 20.0) -> None:
    """Obstacles in red, one path per vehicle, markers every ``marker_every_s`` (squares for leaders,
    circles for followers) and the neighbour links at those instants in green (paper Fig. 7); the legends, right
    of the map, name each vehicle's colour and each mark."""
    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    for o in s.obstacles:
        ax.add_patch(plt.Circle(o.center_m, o.radius_m, color="tab:red", alpha=0.55, lw=0))
    n = flight.position_m.shape[1]
    colors = plt.get_cmap("tab10" if n <= 10 else "tab20")(np.arange(n) % (10 if n <= 10 else 20))
    for i in range(n):
        ax.plot(*flight.position_m[:, i].T, color=colors[i], lw=0.8)
    span = flight.t_s[-1] - flight.t_s[0]
    dt = span / (len(flight.t_s) - 1) if span > 0 else 1.0       # the mean spacing (a live record's is uneven)
    marks = np.arange(0, len(flight.t_s), max(1, int(round(marker_every_s / dt))))
    marks = np.unique(np.append(marks, len(flight.t_s) - 1))
    links = []
    for k in marks:
        p, nb = flight.position_m[k], flight.neighbors[k]
        rows, slots = np.nonzero(nb >= 0)
        links.extend(zip(p[rows], p[nb[rows, slots]]))
        lead = flight.leader[k]
        ax.scatter(*p[~lead].T, s=14, c=colors[~lead], marker="o", zorder=3)
        ax.scatter(*p[lead].T, s=30, c=colors[lead], marker="s", edgecolors="k", linewidths=0.6, zorder=4)
    ax.add_collection(LineCollection(links, colors="tab:green", linewidths=0.6, zorder=2))
    ax.plot(*flight.target_m[0], marker="*", ms=14, color="gold", mec="k", zorder=5)
    moving = flight.target_m[-1].tolist() != flight.target_m[0].tolist()
    if moving:
        ax.plot(*flight.target_m.T, ls=":", color="goldenrod")
        ax.plot(*flight.target_m[-1], marker="*", ms=14, color="gold", mec="k", zorder=5)
    _legends(ax, colors, marker_every_s, bool(s.obstacles), moving)
    ax.set_aspect("equal")
    ax.set_xlabel("x East (m)")
    ax.set_ylabel("y North (m)")
    ax.set_title(title or s.name)
    ax.grid(alpha=0.3)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def _legends(ax, colors, marker_every_s: float, obstacles: bool, moving_target: bool) -> None:
    """Two legends right of the map: each vehicle's colour by id, and what each mark means."""
    n, m = len(colors), (10 if len(colors) <= 10 else 20)        # the palette's size: colours repeat past 20
    vehicles = [Line2D([], [], color=colors[j], lw=1.5, marker="o", ms=4,
                       label=", ".join(str(i) for i in range(j + 1, n + 1, m))) for j in range(min(n, m))]
    first = ax.legend(handles=vehicles, title="vehicle", loc="upper left", bbox_to_anchor=(1.02, 1.0),
                      ncol=1 if n <= 10 else 2, fontsize=8, title_fontsize=8, frameon=False)
    ax.add_artist(first)
    every = f"{marker_every_s:g} s"
    keys = [Line2D([], [], ls="", marker="s", ms=6, mfc="0.7", mec="k", mew=0.6, label=f"leader, every {every}"),
            Line2D([], [], ls="", marker="o", ms=4, mfc="0.5", mec="none", label=f"follower, every {every}"),
            Line2D([], [], color="tab:green", lw=0.8, label="mesh links at those times"),
            Line2D([], [], ls="", marker="*", ms=12, mfc="gold", mec="k", label="target")]
    if moving_target:
        keys.append(Line2D([], [], ls=":", color="goldenrod", label="target's path"))
    if obstacles:
        keys.append(Patch(color="tab:red", alpha=0.55, lw=0, label="obstacle"))
    ax.legend(handles=keys, loc="lower left", bbox_to_anchor=(1.02, 0.0), fontsize=8, frameon=False)
