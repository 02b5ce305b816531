"""A run directory, the contract other tools read: trajectory.csv, metrics.json, scenario.yaml, trajectories.png."""
import json
import logging
from pathlib import Path

import numpy as np

from . import metrics, replay_html as html
from .. import scenario

log = logging.getLogger(__name__)
TRAJECTORY_HEADER = "t,id,x,y,psi,v,role,neighbors"
OUTPUTS = ("trajectory.csv", "metrics.json", "scenario.yaml", "trajectories.png", "replay.html")   # write_run's


def _neighbor_labels(n: int) -> np.ndarray:
    """labels[a + 1, b + 1] is the neighbors cell for index pair (a, b), −1 meaning empty."""
    ids = [""] + [str(i) for i in range(1, n + 1)]
    return np.array([[";".join(x for x in (ids[a], ids[b]) if x) for b in range(n + 1)] for a in range(n + 1)],
                    dtype=object)


_UNUSED = 0                  # a byte of a text block that is not part of the text
_EXACT_MAX = 2.0 ** 52       # scaled values below this are exact integers in a float
_DIGITS4 = np.array([list(f"{i:04d}".encode()) for i in range(10_000)], dtype=np.uint8)   # (10⁴, 4) ASCII


def _digits(x, width: int):
    """ASCII decimal digits of integers 0 ≤ x < 10^width, (R,) → (R, width) uint8 with leading zeros."""
    groups = -(-width // 4)
    out = np.empty((x.size, 4 * groups), np.uint8)
    for g in range(groups - 1, -1, -1):
        x, chunk = np.divmod(x, 10_000)
        out[:, 4 * g:4 * g + 4] = _DIGITS4[chunk]
    return out[:, 4 * groups - width:]


def _text_block(values, decimals: int):
    """Each value's f"{v:.{decimals}f}" as ASCII, one row per value in a (R, W) uint8 block padded with
    _UNUSED, or None when some value is not finite or too large (the caller then formats in Python).
    Digits come from the integer round(|v|·10^decimals); a value whose scaled fraction lies so near one half
    that the float product may have fallen on the wrong side is rounded by Python's own formatting."""
    v = np.asarray(values, dtype=float).ravel()
    scaled = np.abs(v) * 10 ** decimals
    if v.size == 0 or not (np.isfinite(scaled).all() and scaled.max() < _EXACT_MAX):
        return None
    q = np.rint(scaled)
    near_half = np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) <= scaled * 1e-15 + 1e-12
    for r in np.flatnonzero(near_half):
        q[r] = float(f"{abs(v[r]):.{decimals}f}".replace(".", ""))
    q = q.astype(np.int64)
    width = len(str(int(q.max()) // 10 ** decimals))                        # digits before the point
    digits = _digits(q, width + decimals)
    power = 10 ** np.arange(width + decimals - 1, decimals - 1, -1, dtype=np.int64)
    whole = digits[:, :width] * ((q[:, None] >= power) | (power == 10 ** decimals))   # no leading zeros
    sign = np.where(np.signbit(v), np.uint8(45), np.uint8(_UNUSED))[:, None]           # "-"
    if not decimals:
        return np.concatenate((sign, whole), axis=1)
    return np.concatenate((sign, whole, np.full((v.size, 1), 46, np.uint8), digits[:, width:]), axis=1)


def _string_block(strings):
    """Byte strings (dtype S, any shape) as a (R, W) uint8 block padded with _UNUSED."""
    b = np.ascontiguousarray(strings).ravel()
    return b.view(np.uint8).reshape(b.size, -1) if b.itemsize else np.zeros((b.size, 0), np.uint8)


def _trajectory_rows(flight) -> str:
    """trajectory.csv's rows: t, id, x, y, psi, v, role, neighbors per vehicle per step (``write_trajectory``)."""
    t_len, n = flight.position_m.shape[:2]
    labels = _neighbor_labels(n)
    pair = (flight.neighbors[..., 0] + 1, flight.neighbors[..., 1] + 1)
    numbers = ((np.repeat(flight.t_s, n), 2), (np.tile(np.arange(1, n + 1), t_len), 0),
               (flight.position_m[..., 0], 3), (flight.position_m[..., 1], 3), (flight.heading_rad, 5),
               (flight.speed_m_s, 3))
    blocks = [_text_block(v, d) for v, d in numbers]
    if all(b is not None for b in blocks) and t_len * n:
        blocks += [_string_block(np.array([b"follower", b"leader"])[flight.leader.astype(np.intp)]),
                   _string_block(labels.astype(np.bytes_)[pair])]
        comma, newline = np.full((t_len * n, 1), 44, np.uint8), np.full((t_len * n, 1), 10, np.uint8)
        text = np.concatenate([x for b in blocks for x in (b, comma)][:-1] + [newline], axis=1)
        return text[text != _UNUSED].tobytes().decode("ascii")
    cols = [np.asarray(v).ravel().tolist() for v, _ in numbers] + [
        np.where(flight.leader, "leader", "follower").ravel().tolist(), labels[pair].ravel().tolist()]
    return "".join(f"{t:.2f},{i},{x:.3f},{y:.3f},{psi:.5f},{v:.3f},{r},{s}\n" for t, i, x, y, psi, v, r, s in zip(*cols))


def write_trajectory(path, flight) -> None:
    """One row per vehicle per control step: t s, id 1..N, x y m (ENU), psi rad (CCW from East), v m/s,
    role leader|follower, neighbors ids joined by ';'."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(TRAJECTORY_HEADER + "\n")
        f.write(_trajectory_rows(flight))


def write_metrics(out_dir, summary: dict) -> None:
    (Path(out_dir) / "metrics.json").write_text(json.dumps(summary, indent=2, default=str) + "\n", encoding="utf-8")


def write_run(out_dir, flight, s, scheme, seed: int, figure: bool = True, replay_html: bool = False) -> dict:
    """Write the run directory and return its metrics; with replay_html also replay.html (``replay_html``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = metrics.summary(flight, s, scheme, seed)
    write_trajectory(out / "trajectory.csv", flight)
    write_metrics(out, summary)
    (out / "scenario.yaml").write_text(scenario.to_yaml(s), encoding="utf-8")
    if figure:
        from . import plots                   # matplotlib only where a figure is drawn (an agent never does)
        title = f"{s.name} · {getattr(scheme, 'value', scheme)} · {flight.position_m.shape[1]} vehicles · seed {seed}"
        plots.trajectories(flight, s, out / "trajectories.png", title)
    if replay_html and html.missing() is not None:
        log.warning(html.missing())
    elif replay_html:
        title = f"{s.name} · {getattr(scheme, 'value', scheme)} · {flight.position_m.shape[1]} vehicles"
        html.write(out / "replay.html", flight, s, title)
    return summary
