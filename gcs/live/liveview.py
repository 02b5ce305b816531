"""The terminal view of a live flight: one line per vehicle, redrawn in place on a TTY; on anything else
(a pipe, a log file) plain timestamped lines every few seconds. Notes (STATUSTEXT, phase changes) scroll
above the table."""
import math
import sys
import time
from typing import NamedTuple

COLUMNS = ("sysid", "flavour", "mode", "armed", "phase", "role", "nbrs", "V m/s", "to tgt m", "age s")
WIDTHS = (5, 10, 12, 5, 9, 8, 7, 6, 8, 6)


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


def _num(x: float, digits: int = 1) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def format_row(r: Row) -> str:
    cells = (str(r.sysid), r.flavour, r.mode, "yes" if r.armed else "no", r.phase, r.role, r.neighbours or "-",
             _num(r.speed_m_s), _num(r.to_target_m, 0), _num(r.age_s))
    return " ".join(c[:w].ljust(w) for c, w in zip(cells, WIDTHS))


def header() -> str:
    return " ".join(c.ljust(w) for c, w in zip(COLUMNS, WIDTHS))


class LiveView:
    def __init__(self, stream=None, tty: bool | None = None, plain_every_s: float = 5.0, redraw_every_s: float = 0.25):
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty() if tty is None else tty
        self.plain_every_s, self.redraw_every_s = plain_every_s, redraw_every_s
        self.drawn = 0                          # table lines on screen (TTY)
        self.last_draw = -math.inf
        self.last_rows: list[Row] = []
        self.title = ""

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):           # a closed terminal must not end the flight
            pass

    def _erase(self) -> str:
        return f"\x1b[{self.drawn}F\x1b[J" if self.drawn else ""

    def note(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        if self.tty:
            self._write(self._erase() + f"{stamp} {text}\n")
            self.drawn = 0
            self._draw(self.last_rows)
        else:
            self._write(f"{stamp} {text}\n")

    def _draw(self, rows) -> None:
        if not rows:
            return
        lines = [self.title, header()] + [format_row(r) for r in rows]
        self._write("".join(line + "\x1b[K\n" for line in lines))
        self.drawn = len(lines)

    def update(self, rows, title: str = "", force: bool = False) -> None:
        """rows: the rows, or a callable giving them (called only when they are drawn: a large swarm's table
        is not built at every tick)."""
        now = time.monotonic()
        self.title = title
        due = force or now - self.last_draw >= (self.redraw_every_s if self.tty else self.plain_every_s)
        if not callable(rows):
            self.last_rows = list(rows)
        elif due:
            self.last_rows = list(rows())
        if not due:
            return
        if self.tty:
            self._write(self._erase())
            self.drawn = 0
            self._draw(self.last_rows)
        else:
            stamp = time.strftime("%H:%M:%S")
            self._write("".join(f"{stamp} {title} | {format_row(r)}\n" for r in self.last_rows))
        self.last_draw = now
