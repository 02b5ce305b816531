"""What the links carry per vehicle, what the telemetry radios say of themselves, and how the bridge backs off.

Bytes are whole MAVLink frames as they leave or enter the bridge: a frame sent to a vehicle counts for it, a
broadcast (the GCS heartbeat, TIMESYNC) is shared out among the vehicles of its link; a frame taken from a
vehicle counts for it. RADIO_STATUS comes from the ground's own radio (a SiK radio injects it on its serial
side, sysid ``RADIO_SYSID`` 51, compid 68, once for every GCS heartbeat it puts on the air): its ``txbuf`` is
that radio's free transmit buffer in %, which falls when the medium (half duplex, shared by the ground and every
vehicle of the link) carries less than is pushed into it, whichever side pushes.

Back-off, as ArduPilot's ``GCS_MAVLINK::handle_radio_status`` throttles its own streams: each report moves a
slowdown, kept per link, by txbuf < 20 %: +60 ms; < 50 %: +20 ms; > 95 %: −40 ms (while above 200 ms);
> 90 %: −20 ms; within 0 .. ``SLOWDOWN_MAX_S``. The bridge adds it to the interval of the position stream of
every vehicle on that link (``position_interval_s``), asking anew only when the interval it asked last is off by
more than ``RETUNE`` (each ask is a command and its ACK over the same radio), and never slower than
``POSITION_INTERVAL_MAX_S``.
"""
from collections import defaultdict
from dataclasses import dataclass

RADIO_SYSID = 51                  # SiK's RADIO_SOURCE_SYSTEM ("3")
SLOWDOWN_MAX_S = 2.0              # ArduPilot's bound on stream_slowdown_ms
POSITION_INTERVAL_MAX_S = 0.5     # positions at least at 2 Hz: the ages the guidance predicts over stay < --stale
WINDOW_S = 2.0                    # the live view's rates: over this long (vehicle time)
RETUNE = 0.2                      # the position interval asked again when off by more than this fraction


@dataclass
class RadioState:
    """One link's radio, as its last RADIO_STATUS said, and the slowdown it called for."""

    rssi: int = 0
    remrssi: int = 0
    txbuf: int = 100
    noise: int = 0
    remnoise: int = 0
    rxerrors: int = 0
    fixed: int = 0
    heard_at: float | None = None
    reports: int = 0
    lowest_txbuf: int = 100
    slowdown_s: float = 0.0

    def report(self, msg, now: float) -> None:
        for name in ("rssi", "remrssi", "txbuf", "noise", "remnoise", "rxerrors", "fixed"):
            setattr(self, name, int(getattr(msg, name)))
        self.heard_at, self.reports = now, self.reports + 1
        self.lowest_txbuf = min(self.lowest_txbuf, self.txbuf)
        s, free = self.slowdown_s, self.txbuf
        if free < 20:
            s += 0.060
        elif free < 50:
            s += 0.020
        elif free > 95 and s > 0.200:
            s -= 0.040
        elif free > 90:
            s -= 0.020
        self.slowdown_s = min(max(s, 0.0), SLOWDOWN_MAX_S)

    def as_dict(self) -> dict:
        return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in self.__dict__.items()}

    def text(self) -> str:
        return (f"txbuf {self.txbuf} % (lowest {self.lowest_txbuf}), rssi {self.rssi}/{self.remrssi}, "
                f"rxerrors {self.rxerrors}, slowdown {self.slowdown_s * 1000:.0f} ms")


def position_interval_s(rate_hz: float, slowdown_s: float) -> float:
    """The position stream's interval for a formation rate and a link's slowdown."""
    return min(1.0 / rate_hz + slowdown_s, max(POSITION_INTERVAL_MAX_S, 1.0 / rate_hz))


def retune(asked_s: float, wanted_s: float, base_s: float) -> bool:
    """Whether to ask a vehicle for ``wanted_s`` when it was last asked for ``asked_s``: off by more than RETUNE, or
    back at the formation rate's own interval ``base_s``."""
    return abs(wanted_s - asked_s) > RETUNE * asked_s or (wanted_s == base_s != asked_s)


class Traffic:
    """Bytes in and out per vehicle sysid, and each link's radio (link index → RadioState)."""

    def __init__(self):
        self.sent_b = defaultdict(int)
        self.received_b = defaultdict(int)
        self.radios: dict[int, RadioState] = {}
        self.recent: dict[int, tuple[float, float]] = {}     # sysid → (up, down) B/s over the last WINDOW_S
        self._mark = None                                    # (vehicle s, bytes sent, bytes received) at its start

    def sent(self, sysids, size_b: int) -> None:
        """A frame of size_b sent to these vehicles (one: its own; several: a broadcast shared out)."""
        for s in sysids:
            self.sent_b[s] += size_b / len(sysids)

    def received(self, sysid: int, size_b: int) -> None:
        self.received_b[sysid] += size_b

    def radio_status(self, link: int, msg, now: float) -> RadioState:
        radio = self.radios.setdefault(link, RadioState())
        radio.report(msg, now)
        return radio

    def per_vehicle(self, sysids, seconds: float) -> dict:
        """sysid → {"up_b_s", "down_b_s"} over ``seconds`` (vehicle time)."""
        if not seconds > 0:
            return {}
        return {s: {"up_b_s": round(self.sent_b[s] / seconds, 1), "down_b_s": round(self.received_b[s] / seconds, 1)}
                for s in sysids}

    def tick(self, now: float) -> None:
        """Refresh ``recent`` once WINDOW_S has passed since it last was."""
        if self._mark is None:
            self._mark = (now, dict(self.sent_b), dict(self.received_b))
            return
        since, sent, received = self._mark
        if now - since >= WINDOW_S:
            dt = now - since
            self.recent = {s: ((self.sent_b[s] - sent.get(s, 0)) / dt, (self.received_b[s] - received.get(s, 0)) / dt)
                           for s in set(self.sent_b) | set(self.received_b)}
            self._mark = (now, dict(self.sent_b), dict(self.received_b))
