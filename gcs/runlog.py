"""A run directory, the contract other tools read: trajectory.csv, metrics.json, scenario.yaml, trajectories.png."""
import json
from pathlib import Path

import numpy as np
import yaml

from . import metrics, plots, scenario

TRAJECTORY_HEADER = "t,id,x,y,psi,v,role,neighbors"


def _neighbor_labels(n: int) -> np.ndarray:
    """labels[a + 1, b + 1] is the neighbors cell for index pair (a, b), −1 meaning empty."""
    ids = [""] + [str(i) for i in range(1, n + 1)]
    return np.array([[";".join(x for x in (ids[a], ids[b]) if x) for b in range(n + 1)] for a in range(n + 1)],
                    dtype=object)


def write_trajectory(path, flight) -> None:
    """One row per vehicle per control step: t s, id 1..N, x y m (ENU), psi rad (CCW from East), v m/s,
    role leader|follower, neighbors ids joined by ';'."""
    t_len, n = flight.position_m.shape[:2]
    nb = _neighbor_labels(n)[flight.neighbors[..., 0] + 1, flight.neighbors[..., 1] + 1]
    role = np.where(flight.leader, "leader", "follower")
    cols = (np.repeat(flight.t_s, n).tolist(), np.tile(np.arange(1, n + 1), t_len).tolist(),
            flight.position_m[..., 0].ravel().tolist(), flight.position_m[..., 1].ravel().tolist(),
            flight.heading_rad.ravel().tolist(), flight.speed_m_s.ravel().tolist(), role.ravel().tolist(),
            nb.ravel().tolist())
    with open(path, "w", encoding="utf-8") as f:
        f.write(TRAJECTORY_HEADER + "\n")
        f.writelines(f"{t:.2f},{i},{x:.3f},{y:.3f},{psi:.5f},{v:.3f},{r},{s}\n" for t, i, x, y, psi, v, r, s in zip(*cols))


def write_run(out_dir, flight, s, scheme, seed: int, figure: bool = True) -> dict:
    """Write the run directory and return its metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = metrics.summary(flight, s, scheme, seed)
    write_trajectory(out / "trajectory.csv", flight)
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    (out / "scenario.yaml").write_text(yaml.safe_dump(scenario.to_dict(s), sort_keys=False), encoding="utf-8")
    if figure:
        title = f"{s.name} · {getattr(scheme, 'value', scheme)} · {flight.position_m.shape[1]} vehicles · seed {seed}"
        plots.trajectories(flight, s, out / "trajectories.png", title)
    return summary
