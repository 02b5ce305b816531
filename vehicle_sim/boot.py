"""How an autopilot boots, from power-on to arming: what it reports and refuses meanwhile, in simulated time.

Each flavour has a ``Timeline`` measured on its firmware (ArduCopter and ArduPlane SITL 4.7.0-dev from
power-on, tests/data/ardupilot-sitl/*_boot.tlog; docs/vehicle_sim.md): when telemetry starts, when the
reported position stops being lat = lon = 0, the GPS fix, home, each EKF_STATUS_REPORT flags value, the boot's
STATUSTEXTs, and the texts an arming attempt is refused with until arming is accepted. ``Boot`` scales a
timeline so that arming is accepted at ``boot_s`` (``--boot-s``; 0: everything at once, the instant boot of
a simulator that has nothing to boot). A vehicle without GPS (``fix`` False: no sky, a dead receiver) stays
where its boot is just before the fix, reporting and refusing as it does there.
"""
import math
from typing import NamedTuple


class Timeline(NamedTuple):
    armable_s: float                 # arming accepted from here (the end of the boot)
    streams_s: float                 # telemetry streams start (heartbeats from 0)
    position_s: float                # GLOBAL_POSITION_INT's lat/lon are no longer 0 (ArduPilot) / it is sent (PX4)
    fix_s: float                     # GPS_RAW_INT reports a 3D fix
    home_s: float                    # home set: HOME_POSITION sent
    ekf: tuple = ()                  # (from s, EKF_STATUS_REPORT flags); () for a firmware that sends none
    position_ok_s: float = 0.0       # the EKF uses GPS: modes that need a position may be entered
    texts: tuple = ()                # (at s, STATUSTEXT) sent once during the boot
    refusals: tuple = ()             # (until s, (texts,)): an arming attempt before then is refused with these
    unfixed_positions: bool = True   # GLOBAL_POSITION_INT with lat = lon = 0 before position_s (ArduPilot)


class Boot:
    """A timeline scaled so that arming is accepted at boot_s (None: the firmware's own duration)."""

    def __init__(self, timeline: Timeline, boot_s: float | None = None, fix: bool = True):
        if boot_s is not None and not boot_s >= 0:
            raise ValueError(f"--boot-s must be >= 0, not {boot_s}")
        self.timeline = timeline
        self.scale = 1.0 if boot_s is None else boot_s / timeline.armable_s
        self.texts = sorted((self.at(t), text) for t, text in timeline.texts) if self.scale > 0 else []
        self.next_text = 0
        self.gps_lost_s = math.inf if fix else self.at(timeline.fix_s)     # where the boot stops without a fix

    def _clamped(self, t_s: float) -> float:
        return t_s if t_s < self.gps_lost_s else math.nextafter(self.gps_lost_s, -math.inf)

    def at(self, t_s: float) -> float:
        """A time of the firmware's boot on this one's clock."""
        return t_s * self.scale

    @property
    def boot_s(self) -> float:
        return self.at(self.timeline.armable_s)

    def streams(self, t_s) -> bool:
        return t_s >= self.at(self.timeline.streams_s)

    def position(self, t_s) -> bool:
        return self._clamped(t_s) >= self.at(self.timeline.position_s)

    def fix(self, t_s) -> bool:
        return self._clamped(t_s) >= self.at(self.timeline.fix_s)

    def home(self, t_s) -> bool:
        return self._clamped(t_s) >= self.at(self.timeline.home_s)

    def position_ok(self, t_s) -> bool:
        return self._clamped(t_s) >= self.at(self.timeline.position_ok_s)

    def armable(self, t_s) -> bool:
        return self._clamped(t_s) >= self.boot_s

    def ekf_flags(self, t_s) -> int | None:
        """EKF_STATUS_REPORT's flags now; None before its first report (or for a firmware that sends none)."""
        flags, t_s = None, self._clamped(t_s)
        for start_s, value in self.timeline.ekf:
            if t_s >= self.at(start_s):
                flags = value
        return flags

    def refusals(self, t_s) -> tuple:
        """The texts an arming attempt now is refused with; () once armable."""
        if self.armable(t_s):
            return ()
        t_s = self._clamped(t_s)
        return next((texts for until_s, texts in self.timeline.refusals if t_s < self.at(until_s)),
                    self.timeline.refusals[-1][1])

    def texts_due(self, t_s) -> list:
        """The boot's STATUSTEXTs whose time has come since the last call."""
        due = []
        while self.next_text < len(self.texts) and self.texts[self.next_text][0] <= t_s:
            due.append(self.texts[self.next_text][1])
            self.next_text += 1
        return due
