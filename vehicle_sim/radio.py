"""A SiK-like telemetry radio network on a link: a limited air rate with the SiK firmware's per-packet overhead,
half duplex (the ground radio and every vehicle's radio share one medium, in TDM windows taken in turn), and a
transmit buffer in each radio that fills and drops what no longer fits (tail drop).

Timing as SiK's ``tdm_init`` computes it (Firmware/radio/tdm.c), in its 16 µs ticks: a byte takes
⌊(8 + 8·10⁶/rate)/16⌋ + 1 ticks; every air packet adds a fixed latency of 13 byte times + 13 ticks (sync,
header, length, CRC; 8 + 10/2 bytes) and 3 more bytes of preamble (16 nibbles, not the 10 assumed there), and
a 2-byte TDM trailer; a packet carries at most 250 bytes of MAVLink frames, packed whole as SiK's
``mavlink_frame`` packs them. With ECC (golay 23/12) every byte costs twice, a packet 4 (doubled) bytes more
and carries at most 118. A radio sends in its window (3 full packets, at most MAX_WINDOW 131 ms), then the
medium turns round (a silence of 2 packet latencies) to the other side, as in SiK's two-radio TDM: the ground
radio and the air side take turns, and the air side's turns go to the vehicles' radios one after another (the
ground gets half of a saturated medium, each of N vehicles 1/(2N)); a radio with nothing to send hands its window over at once, and one that has spent its window while no other has
anything gets the medium back after an empty packet and two silences. An idle medium starts a frame at once (SiK's radios would wait
for their window: up to ~0.13 s more latency, not modelled).

The work is per frame (one deque entry per datagram or TCP read, one packet per batch), never per byte; a
turn-round looks for the next radio with something to send (O(radios) once a window).
"""
import math
from collections import deque
from typing import NamedTuple

TICK_S = 16e-6                  # SiK's timer2 tick
TRAILER_B = 2                   # struct tdm_trailer (no AES)
MAX_PACKET_B = 252              # MAX_PACKET_LENGTH
MAX_WINDOW_TICKS = 131 * 62     # MAX_WINDOW 131 ms, as tdm_init converts it (1000/16 in integers)
BUFFER_B = 1850                 # the serial receive buffer of SiK on Si1000 radios (RX_BUFF_MAX): what waits for air
GROUND = 0                      # the ground radio; the vehicles' radios are 1..N


class Air(NamedTuple):
    """One radio's air timing, seconds."""

    byte_s: float               # a byte on the air
    packet_s: float             # every packet's fixed latency (preamble, sync, header, CRC)
    payload_max_b: int          # MAVLink bytes one packet carries at most
    window_s: float             # a side's transmit window
    silence_s: float            # the turn-round between windows

    def packet_air_s(self, payload_b: int) -> float:
        return self.packet_s + (payload_b + TRAILER_B) * self.byte_s


def air_timing(bitrate_bps: float, ecc: bool = False) -> Air:
    """SiK's tdm_init timing for an air rate in bit/s (ECC: golay)."""
    if not (math.isfinite(bitrate_bps) and 1000 <= bitrate_bps <= 10_000_000):
        raise ValueError(f"--radio wants an air rate in bit/s within 1000..10000000, got {bitrate_bps:g}")
    ticks_per_byte = int((8 + 8e6 / bitrate_bps) / 16) + 1
    latency = 13 * ticks_per_byte + 13
    payload = MAX_PACKET_B - TRAILER_B
    if ecc:
        payload = MAX_PACKET_B // 2 - (6 + TRAILER_B)
        ticks_per_byte *= 2
        latency += 4 * ticks_per_byte
    silence = 2 * latency
    window = min(3 * (latency + payload * ticks_per_byte), MAX_WINDOW_TICKS)
    latency += 3 * ticks_per_byte                       # the real preamble (16), after the round timings
    return Air(ticks_per_byte * TICK_S, latency * TICK_S, payload, window * TICK_S, silence * TICK_S)


class Radio:
    """The radios of one link (the ground's, GROUND, and one per vehicle, 1..N) and their shared medium. ``push``
    a frame (any object, with its size) into a radio at a time; ``pop_due`` gives each frame at the end of the air
    packet that carried it, in air order; ``on_framed(radio, items)`` is told of every packet as it goes on the
    air (SiK's check_response)."""

    def __init__(self, bitrate_bps: float, radios: int = 2, buffer_b: int = BUFFER_B, ecc: bool = False,
                 on_framed=None):
        if not buffer_b >= 64:
            raise ValueError(f"--radio-buffer wants at least 64 bytes, got {buffer_b}")
        self.air, self.buffer_b, self.on_framed = air_timing(bitrate_bps, ecc), int(buffer_b), on_framed
        self.queues = [deque() for _ in range(radios)]     # per radio: (arrival s, size B, item) waiting for air
        self.queued_b = [0] * radios
        self.in_air = deque()                   # (end s, radio, item), in air order
        self.clock_s = 0.0                      # the medium is taken until here
        self.turn, self.window_end_s = GROUND, self.air.window_s
        self.last_air = 0                       # the vehicle radio (index from 0) that last had the air side's turn
        self.dropped = [0] * radios             # frames that did not fit the buffer
        self.aired_b = [0] * radios

    def push(self, radio: int, t_s: float, item, size_b: int) -> bool:
        """A frame reaches a radio's buffer at t_s; False (dropped) if it does not fit."""
        self.advance(t_s)
        if self.queued_b[radio] + size_b > self.buffer_b:
            self.dropped[radio] += 1
            return False
        self.queues[radio].append((t_s, size_b, item))
        self.queued_b[radio] += size_b
        self.advance(t_s)                       # an idle medium takes it at once
        return True

    def free_percent(self, radio: int) -> int:
        """SiK's serial_read_space(): the buffer's free space in %, counted in 8-byte units."""
        return 100 * ((self.buffer_b - self.queued_b[radio]) // 8) // (self.buffer_b // 8)

    def pop_due(self, t_s: float):
        """The frames whose air packet has ended by t_s: (end s, radio, item)."""
        self.advance(t_s)
        while self.in_air and self.in_air[0][0] <= t_s:
            yield self.in_air.popleft()

    @property
    def next_due_s(self) -> float:
        """When something next happens on the air: a packet ends, or the next one can start."""
        busy = self.clock_s if any(self.queued_b) else math.inf
        return min(self.in_air[0][0] if self.in_air else math.inf, busy)

    def _ready(self, radio, at_s) -> bool:
        q = self.queues[radio]
        return bool(q) and q[0][0] <= at_s

    def _next_ready(self, current, at_s):
        """Who has the medium after ``current``: SiK's two-slot round, the ground radio and the air side in turn,
        the air side's turns going to the vehicles' radios one after another; None if nobody else has a frame."""
        if current != GROUND and self._ready(GROUND, at_s):
            return GROUND
        n = len(self.queues) - 1                        # vehicles' radios, 1..n
        return next((r for r in ((self.last_air + k) % n + 1 for k in range(1, n + 1))
                     if r != current and self._ready(r, at_s)), None)

    def _take_turn(self, radio, at_s):
        self.turn, self.window_end_s = radio, at_s + self.air.window_s
        if radio != GROUND:
            self.last_air = radio - 1

    def advance(self, t_s: float) -> None:
        """Put on the air every packet that starts by t_s."""
        a = self.air
        while self.clock_s <= t_s:
            radio, now = self.turn, self.clock_s
            if self._ready(radio, now) and self._send(radio, now):
                continue
            following = self._next_ready(radio, now)
            if following is not None:                       # its turn is over: turn round to the next one
                self.clock_s = now + a.silence_s
                self._take_turn(following, self.clock_s)
            elif self._ready(radio, now):                   # window spent, nobody else has anything
                self.clock_s = now + 2 * a.silence_s + a.packet_air_s(0)
                self.window_end_s = self.clock_s + a.window_s
            else:                                           # idle until the next frame arrives
                heads = [(q[0][0], r) for r, q in enumerate(self.queues) if q]
                first_s, first = min(heads) if heads else (math.inf, radio)
                if first_s > t_s:
                    self.clock_s, self.window_end_s = t_s, t_s + a.window_s
                    return
                self.clock_s = first_s + (a.silence_s if first != radio else 0.0)
                self._take_turn(first, self.clock_s)

    def _send(self, radio, now) -> bool:
        """One packet from a radio at now, of the whole frames that have arrived and fit; False if none fits the
        window's rest. A chunk bigger than a packet (a TCP read) goes as back-to-back packets of its own."""
        a, q = self.air, self.queues[radio]
        room = min(a.payload_max_b, int((self.window_end_s - now - a.packet_s) / a.byte_s) - TRAILER_B - 1)
        head_b = q[0][1]
        if head_b > a.payload_max_b:
            packets = math.ceil(head_b / a.payload_max_b)
            end = now + packets * a.packet_air_s(0) + head_b * a.byte_s
            items, size = [q.popleft()[2]], head_b
        elif head_b <= room:
            items, size = [], 0
            while q and q[0][0] <= now and size + q[0][1] <= room:
                _, b, item = q.popleft()
                items.append(item)
                size += b
            end = now + a.packet_air_s(size)
        else:
            return False
        self.queued_b[radio] -= size
        self.aired_b[radio] += size
        self.in_air.extend((end, radio, item) for item in items)
        self.clock_s = end
        if self.on_framed is not None:
            self.on_framed(radio, items)
        return True

    def capacity_b_s(self, both_ways: bool = False) -> float:
        """MAVLink bytes per second the medium carries when saturated: one radio sending with the others idle, or
        (both_ways) two or more sending in turn, their sum."""
        a = self.air
        per_window, t = 0, 0.0
        while True:                             # full packets, then what the window's rest still takes
            room = min(a.payload_max_b, int((a.window_s - t - a.packet_s) / a.byte_s) - TRAILER_B - 1)
            if room <= 0:
                break
            per_window += room
            t += a.packet_air_s(room)
        cycle = a.window_s + (a.silence_s if both_ways else 2 * a.silence_s + a.packet_air_s(0))
        return per_window / cycle
