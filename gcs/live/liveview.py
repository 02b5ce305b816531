"""The terminal view of a live flight.

On a terminal: a table redrawn in place (rich's Live and Table), one row per vehicle, under a live formation
summary (``Formation``: d_min, d_mean against d̄, clearance to the obstacles, distance to the target); notes
(STATUSTEXT, phase changes) scroll above it. Anywhere else (a pipe, a log file, ``--plain``): no redraws, one
timestamped line per event: each note, each vehicle's change of phase, mode, arming or staleness, and the
formation summary every ``plain_every_s``.
"""
import logging
import math
import sys
import time
from typing import NamedTuple

import numpy as np

COLUMNS = ("sysid", "flavour", "mode", "armed", "phase", "role", "nbrs", "V m/s", "to tgt m", "age s", "B/s up/dn")


class Row(NamedTuple):
    sysid: int
    flavour: str
    mode: str
    armed: bool
    phase: str
    role: str
    neighbours: str
    speed_m_s: float
    to_target_m: float
    age_s: float
    up_b_s: float = math.nan           # what the link carried to it and from it lately
    down_b_s: float = math.nan


class Formation(NamedTuple):
    """The formation now (m): the closest pair, the mean mesh link against d̄, the closest obstacle surface,
    the centroid's distance to the target."""
    d_min_m: float
    d_mean_m: float
    d_desired_m: float
    clearance_m: float
    to_target_m: float


def formation(position_m, neighbours, s, target_m) -> Formation:
    """position_m (N, 2) with NaN where unknown; neighbours (N, 2) column indices, -1 for none; s: the scenario."""
    p = np.asarray(position_m, dtype=float)
    known = np.isfinite(p).all(axis=1)
    gap = np.linalg.norm(p[:, None] - p[None], axis=-1)
    gap[np.eye(len(p), dtype=bool) | ~known[:, None] | ~known[None]] = np.inf
    nb = np.asarray(neighbours, dtype=int).reshape(len(p), -1)
    i, k = np.nonzero(nb >= 0)
    links = gap[i, nb[i, k]]
    links = links[np.isfinite(links)]
    obstacles = s.obstacle_arrays
    clear = np.linalg.norm(p[known, None] - obstacles.center_m, axis=-1) - obstacles.radius_m
    to_target = np.linalg.norm(p[known].mean(axis=0) - target_m) if known.any() else math.nan
    return Formation(float(gap.min()) if known.sum() > 1 else math.nan, float(links.mean()) if len(links) else math.nan,
                     s.parameters.d_desired_m, float(clear.min()) if clear.size else math.inf, float(to_target))


def _num(x: float, digits: int = 1) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def summary_text(f: Formation) -> str:
    return (f"d_min {_num(f.d_min_m)} m | d_mean {_num(f.d_mean_m)} m (d̄ {f.d_desired_m:g}) | "
            f"clearance {_num(f.clearance_m)} m | to target {_num(f.to_target_m, 0)} m")


def cells(r: Row) -> tuple:
    return (str(r.sysid), r.flavour, r.mode, "yes" if r.armed else "no", r.phase, r.role, r.neighbours or "-",
            _num(r.speed_m_s), _num(r.to_target_m, 0), _num(r.age_s),
            "-" if not math.isfinite(r.up_b_s) else f"{r.up_b_s:.0f}/{r.down_b_s:.0f}")


class LiveView:
    def __init__(self, stream=None, tty: bool | None = None, plain_every_s: float = 10.0,
                 redraw_every_s: float = 0.25, stale_s: float = 1.5):
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty() if tty is None else tty
        self.plain_every_s, self.redraw_every_s, self.stale_s = plain_every_s, redraw_every_s, stale_s
        self.last_draw = self.last_summary = -math.inf
        self.last_rows: list[Row] = []
        self.said = {}                          # sysid → (phase, mode, armed, stale) last printed (plain)
        self.live = None                        # rich.live.Live once drawn (terminal)

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):           # a closed terminal must not end the flight
            pass

    def note(self, text: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} {text}"
        if self.live is not None:
            self.live.console.print(line, markup=False, highlight=False)
        else:
            self._write(line + "\n")

    def _table(self, rows, title: str, summary: Formation | None):
        from rich.console import Group
        from rich.table import Table
        from rich.text import Text
        table = Table(title=title, title_justify="left", box=None, header_style="bold", padding=(0, 1),
                      pad_edge=False, collapse_padding=True)
        for name in COLUMNS:
            table.add_column(name, no_wrap=True)
        for r in rows:
            style = "dim" if r.role == "stale" or r.phase in ("unheard", "left out") else None
            table.add_row(*cells(r), style=style)
        return Group(Text(summary_text(summary), style="bold"), table) if summary is not None else table

    def _draw(self, rows, title, summary) -> None:
        from rich.console import Console
        from rich.live import Live
        if self.live is None:
            console = Console(file=self.stream, force_terminal=True, force_interactive=True)
            self.live = Live(console=console, auto_refresh=False, redirect_stdout=False, redirect_stderr=True)
            self.live.start()
            self._logs = [(h, h.setStream(sys.stderr)) for h in logging.getLogger().handlers     # above the table
                          if type(h) is logging.StreamHandler and h.stream is sys.__stderr__]
        self.live.update(self._table(rows, title, summary), refresh=True)

    def _events(self, rows, summary, now: float) -> None:
        """Plain: a line per vehicle whose phase, mode, arming or staleness changed; the summary now and then."""
        for r in rows:
            key = (r.phase, r.mode, r.armed, r.role == "stale" or r.age_s > self.stale_s)
            if self.said.get(r.sysid) != key:
                self.said[r.sysid] = key
                self.note(f"vehicle {r.sysid}: {r.phase}" + (f" {r.role}" if r.role else "") +
                          f" | {r.flavour} {r.mode} | {'armed' if r.armed else 'disarmed'}" +
                          (" | stale" if key[3] and r.phase != "unheard" else ""))
        if summary is not None and now - self.last_summary >= self.plain_every_s:
            self.last_summary = now
            self.note(summary_text(summary))

    def update(self, rows, title: str = "", force: bool = False, summary=None) -> None:
        """rows: the rows, or a callable giving them (called only when they are drawn: a large swarm's table
        is not built at every tick); summary: a Formation, or a callable giving one, or None."""
        now = time.monotonic()
        if not (force or now - self.last_draw >= self.redraw_every_s):
            return
        self.last_draw = now
        self.last_rows = list(rows() if callable(rows) else rows)
        summary = summary() if callable(summary) else summary
        try:
            if self.tty:
                self._draw(self.last_rows, title, summary)
            else:
                self._events(self.last_rows, summary, now)
        except (OSError, ValueError):           # a closed terminal must not end the flight
            pass

    def close(self) -> None:
        """Leave the last table on the screen; what is printed after goes below it."""
        if self.live is not None:
            for handler, stream in self._logs:
                handler.setStream(stream)
            self.live.stop()
            self.live = None
