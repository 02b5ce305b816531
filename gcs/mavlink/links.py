"""The one place that opens MAVLink connections, multiplexes them on the asyncio loop, and logs traffic.

Any pymavlink connection string works (``udpin:``, ``udpout:``, ``udp:``, ``tcp:``, ``tcpin:``,
``/dev/ttyUSB0,57600``). Messages from every link arrive through one callback with the link index; a
vehicle is answered on the link it was last heard on. Every message in (but foreign ones: the log holds what
the bridge took, so that a replay sees what it saw) and out goes to the ``.tlog`` (8-byte big-endian µs
timestamp + the raw packet, what ``mavlogdump.py`` reads).

UDP is read a datagram at a time, so every frame is known by its sender (a datagram holds whole frames: a
partial one left at its end is garbage). The expected sysids are pinned to their first source
(``gcs.mavlink.sources``): frames claiming them from elsewhere are dropped (``sources.foreign``), and on a
``udpin`` link only the pinned peers are answered (pymavlink answers every peer it ever heard).

With a signing key every link signs all it sends (one link_id per link); unsigned telemetry is accepted
unless ``require_signed`` (then only RADIO_STATUS may be unsigned, as on ArduPilot); a wrongly signed or
replayed packet is always dropped (counted in ``bad_frames``).
"""
import ipaddress
import logging
import os
import struct
import time

os.environ.setdefault("MAVLINK20", "1")           # speak MAVLink 2 from the first packet
from pymavlink import mavutil  # noqa: E402

from . import signing  # noqa: E402
from .sources import Sources  # noqa: E402
from .traffic import Traffic  # noqa: E402

log = logging.getLogger(__name__)
MAX_MESSAGES_PER_READ = 2000
MAX_DATAGRAM = 65535
MAV_TYPE_GCS = 6
NETWORK = ("udp", "tcp", "mcast")         # connection strings of network links (the rest: serial devices)


def loopback(url: str) -> bool:
    """Whether a network link's host is this computer's loopback (127.0.0.0/8, ::1, localhost): nobody
    else can reach it, so no warning about signing. 0.0.0.0 listens on every interface: not loopback."""
    host = url.split(":", 1)[1].rsplit(":", 1)[0].strip("[]") if ":" in url else ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
TCP_RETRY_S = 0.5                         # between connection attempts to a tcp: peer not listening yet
RECONNECT_RETRIES = 3                     # pymavlink's own, for a tcp: link that drops in flight


class LinkError(RuntimeError):
    """A connection could not be opened."""


def _open(url: str, sysid: int, compid: int, timeout_s: float = 0.0):
    """One pymavlink connection. A ``tcp:`` peer that does not listen yet (an autopilot still booting, a SITL
    started after the bridge) is retried every TCP_RETRY_S for timeout_s (wall seconds), as QGroundControl and
    MAVProxy keep trying; then LinkError."""
    device, baud = url, 57600
    if "," in url and not url.startswith(("udp", "tcp")):           # serial: /dev/ttyUSB0,57600
        device, _, rate = url.partition(",")
        baud = int(rate)
    end, noted = time.monotonic() + timeout_s, False
    while True:
        try:
            conn = mavutil.mavlink_connection(device, baud=baud, source_system=sysid, source_component=compid,
                                              autoreconnect=True, dialect="ardupilotmega", retries=0)
            conn.retries = RECONNECT_RETRIES         # a reconnect in flight tries as pymavlink's default does
            return conn
        except Exception as e:                                        # pymavlink raises many kinds
            refused = url.startswith("tcp:") and isinstance(e, OSError)
            if not refused or time.monotonic() >= end:
                waited = f" (retried for {timeout_s:.0f} s)" if refused and timeout_s > 0 else ""
                raise LinkError(f"cannot open {url!r}: {e}{waited}") from e
            if not noted:
                log.warning("%s: nothing listens yet (%s); retrying for up to %.0f s", url, e, timeout_s)
                noted = True
            time.sleep(min(TCP_RETRY_S, max(end - time.monotonic(), 0.0)))


def forget_partial_frame(parser) -> bool:
    """A datagram holds whole frames: bytes left in the parser after one are garbage, not the next frame's start."""
    if parser.buf_len() == 0:
        return False
    parser.buf, parser.buf_index = bytearray(), 0
    parser.expected_length = mavutil.mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    return True


def _read_datagrams(conn) -> None:
    """Make a pymavlink UDP connection parse one datagram's frames before it reads the next (it appends the
    next datagram first), and record the sender of the datagram being parsed in ``conn.sender``."""
    conn.sender = None

    def recv(n=None):
        if conn.mav.buf_len():
            return b""
        try:
            data, conn.sender = conn.port.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b""
        if conn.udp_server:
            conn.clients.add(conn.sender)
        return data
    conn.recv = recv


class TLog:
    """Timestamped raw packets, in and out, in one file."""

    def __init__(self, path):
        self.file = open(path, "wb")

    def write(self, buf: bytes) -> None:
        self.file.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(buf))

    def close(self) -> None:
        self.file.close()


class Links:
    """Several pymavlink connections seen as one: ``on_message(msg, link_index)`` for each parsed message
    (a true result stops this read once pymavlink's buffer is empty: the socket's rest is read in the loop's next
    iteration);
    ``send(sysid, msg)`` on the vehicle's link; ``broadcast(msg)`` (heartbeats) on every link."""

    def __init__(self, urls, sysid: int = 254, compid: int = 190, tlog_path=None, signing_key: bytes | None = None,
                 require_signed: bool = False, pin_sysids=(), quiet_s: float = 1.5, clock=time.monotonic,
                 open_timeout_s: float = 0.0):
        """pin_sysids: the vehicles pinned to their first source; quiet_s: how long (clock() seconds) their
        old source must be silent before they may move; open_timeout_s: how long (wall s) to keep trying
        ``tcp:`` peers that do not listen yet, all links together."""
        self._loop, self._readers, self.tlog = None, {}, None
        if not urls:
            raise LinkError("no --connect given")
        self.urls = list(urls)
        self.conns = []
        end = time.monotonic() + open_timeout_s
        try:
            for url in self.urls:
                self.conns.append(_open(url, sysid, compid, max(end - time.monotonic(), 0.0)))
        except LinkError:
            self.close()
            raise
        if signing_key is not None:
            allow = signing.radio_status_only if require_signed else signing.any_unsigned
            for i, conn in enumerate(self.conns):
                signing.setup(conn.mav, signing_key, allow, link_id=i)
        for conn in self.conns:
            if isinstance(conn, mavutil.mavudp):
                _read_datagrams(conn)
        network = [url for url in self.urls if url.startswith(NETWORK) and not loopback(url)]
        if signing_key is None and network:
            log.warning("%s: network link without signing: anyone who reaches it can send telemetry for the "
                        "vehicles and commands to them. Positions are checked for plausibility and each vehicle is "
                        "pinned to its first source, but only --signing-key FILE (the same key on the vehicles) "
                        "authenticates them", ", ".join(network))
        self.sources = Sources(pin_sysids, quiet_s, self._source_name)
        self.vehicles = set(pin_sysids)
        self.traffic = Traffic()                 # bytes per vehicle each way, the radios' reports
        self.clock = clock
        self.tlog = TLog(tlog_path) if tlog_path else None
        self.route: dict[int, int] = {}          # sysid → index of the link it was last heard on
        self.bad_frames = 0
        self.last_heard_wall = [None] * len(self.conns)
        self.on_message = None

    # --- the loop ---
    def attach(self, loop, on_message) -> None:
        self._loop, self.on_message = loop, on_message
        for i in range(len(self.conns)):
            self._register(i)

    def _register(self, i: int) -> None:
        fd = getattr(self.conns[i], "fd", None)
        old = self._readers.get(i)
        if old == fd:
            return
        if old is not None:
            self._loop.remove_reader(old)
            del self._readers[i]
        if fd is not None:
            self._loop.add_reader(fd, self._readable, i)
            self._readers[i] = fd

    def _readable(self, i: int) -> None:
        conn, due = self.conns[i], False
        for _ in range(MAX_MESSAGES_PER_READ):
            try:
                msg = conn.recv_msg()
            except Exception as e:               # a broken frame or socket error must not end the loop
                self.bad_frames += 1
                log.warning("%s: receive failed: %s", self.urls[i], e)
                break
            if msg is None:
                if hasattr(conn, "sender") and forget_partial_frame(conn.mav):
                    self.bad_frames += 1
                    log.debug("%s: dropped a partial frame", self.urls[i])
                    continue
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.bad_frames += 1
                log.debug("%s: dropped bad data: %s", self.urls[i], getattr(msg, "reason", ""))
                continue
            src = msg.get_srcSystem()
            autopilot = kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != MAV_TYPE_GCS
            if not self.sources.accept(src, (i, getattr(conn, "sender", None)), autopilot, self.clock()):
                continue
            if self.tlog:
                self.tlog.write(msg.get_msgbuf())
            self.traffic.received(src, len(msg.get_msgbuf()))
            self.last_heard_wall[i] = time.monotonic()
            if msg.get_srcComponent() == 1 or src not in self.route:
                self.route[src] = i
            try:
                due = self.on_message(msg, i) or due
            except Exception:                    # a handler bug is logged, the loop goes on
                log.exception("handling %s from %d failed", msg.get_type(), src)
            if due and not conn.mav.buf_len():   # something is due now: let the loop run it; what is still in the
                break                            # socket is read next (pymavlink's own buffer only wakes no select)
        self._register(i)                        # tcpin/tcp reconnects change the descriptor

    def _source_name(self, source) -> str:
        i, addr = source
        return self.urls[i] if addr is None else f"{self.urls[i]} from {addr[0]}:{addr[1]}"

    # --- sending ---
    def _send_on(self, i: int, msg, to=None, sysids=None) -> None:
        """Send on link i; on a udpin link, to the peers ``to`` (default: every peer pinned on it, or, with none
        pinned yet, every peer heard). Its bytes count for ``sysids`` (default: the vehicles last heard on it)."""
        conn = self.conns[i]
        if getattr(conn, "udp_server", False):
            to = to or self.sources.addresses(i)
            if to:
                conn.clients = set(to)
        try:
            conn.mav.send(msg)
        except Exception as e:
            log.warning("%s: send failed: %s", self.urls[i], e)
            return
        if self.tlog:
            self.tlog.write(msg.get_msgbuf())
        self.traffic.sent(sysids or [s for s in self.vehicles if self.route.get(s) == i], len(msg.get_msgbuf()))

    def send(self, sysid: int, msg) -> bool:
        """Send to one vehicle on its link; False if it was never heard (nothing sent)."""
        i = self.route.get(sysid)
        if i is None:
            return False
        _, addr = self.sources.pinned.get(sysid, (i, None))
        self._send_on(i, msg, None if addr is None else {addr}, [sysid])
        return True

    def note(self, packed: bytes) -> None:
        """Write a packed message to the tlog only, nothing sent (the flight recorder's, ``gcs.study.recorder``)."""
        if self.tlog:
            self.tlog.write(packed)

    def broadcast(self, msg) -> None:
        for i in range(len(self.conns)):
            self._send_on(i, msg)

    @property
    def mav(self):
        """An encoder (the first link's): build messages with ``links.mav.xxx_encode(...)``."""
        return self.conns[0].mav

    def close(self) -> None:
        if self._loop is not None:
            for fd in self._readers.values():
                try:
                    self._loop.remove_reader(fd)
                except Exception:
                    pass
            self._readers.clear()
        for conn in self.conns:
            try:
                conn.close()
            except Exception:
                pass
        if self.tlog:
            self.tlog.close()
            self.tlog = None
