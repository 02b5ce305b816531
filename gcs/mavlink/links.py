"""The one place that opens MAVLink connections, multiplexes them on the asyncio loop, and logs traffic.

Any pymavlink connection string works (``udpin:``, ``udpout:``, ``udp:``, ``tcp:``, ``tcpin:``,
``/dev/ttyUSB0,57600``). Messages from every link arrive through one callback with the link index; a
vehicle is answered on the link it was last heard on. Every message in and out goes to the ``.tlog``
(8-byte big-endian µs timestamp + the raw packet, what ``mavlogdump.py`` reads).

With a signing key every link signs all it sends (one link_id per link); unsigned telemetry is accepted
unless ``require_signed`` (then only RADIO_STATUS may be unsigned, as on ArduPilot); a wrongly signed or
replayed packet is always dropped (counted in ``bad_frames``).
"""
import logging
import os
import struct
import time

os.environ.setdefault("MAVLINK20", "1")           # speak MAVLink 2 from the first packet
from pymavlink import mavutil  # noqa: E402

from . import signing  # noqa: E402

log = logging.getLogger(__name__)
MAX_MESSAGES_PER_READ = 2000


class LinkError(RuntimeError):
    """A connection could not be opened."""


def _open(url: str, sysid: int, compid: int):
    device, baud = url, 57600
    if "," in url and not url.startswith(("udp", "tcp")):           # serial: /dev/ttyUSB0,57600
        device, _, rate = url.partition(",")
        baud = int(rate)
    try:
        return mavutil.mavlink_connection(device, baud=baud, source_system=sysid, source_component=compid,
                                          autoreconnect=True, dialect="ardupilotmega")
    except Exception as e:                                            # pymavlink raises many kinds
        raise LinkError(f"cannot open {url!r}: {e}") from e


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
                 require_signed: bool = False):
        if not urls:
            raise LinkError("no --connect given")
        self.urls = list(urls)
        self.conns = []
        try:
            for url in self.urls:
                self.conns.append(_open(url, sysid, compid))
        except LinkError:
            self.close()
            raise
        if signing_key is not None:
            allow = signing.radio_status_only if require_signed else signing.any_unsigned
            for i, conn in enumerate(self.conns):
                signing.setup(conn.mav, signing_key, allow, link_id=i)
        self.tlog = TLog(tlog_path) if tlog_path else None
        self.route: dict[int, int] = {}          # sysid → index of the link it was last heard on
        self.bad_frames = 0
        self.last_heard_wall = [None] * len(self.conns)
        self._readers = {}                       # link index → fd registered
        self._loop = None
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
                break
            if msg.get_type() == "BAD_DATA":
                self.bad_frames += 1
                log.debug("%s: dropped bad data: %s", self.urls[i], getattr(msg, "reason", ""))
                continue
            self.last_heard_wall[i] = time.monotonic()
            if self.tlog:
                self.tlog.write(msg.get_msgbuf())
            src = msg.get_srcSystem()
            if msg.get_srcComponent() == 1 or src not in self.route:
                self.route[src] = i
            try:
                due = self.on_message(msg, i) or due
            except Exception:                    # a handler bug is logged, the loop goes on
                log.exception("handling %s from %d failed", msg.get_type(), src)
            if due and not conn.mav.buf_len():   # something is due now: let the loop run it; what is still in the
                break                            # socket is read next (pymavlink's own buffer only wakes no select)
        self._register(i)                        # tcpin/tcp reconnects change the descriptor

    # --- sending ---
    def _send_on(self, i: int, msg) -> None:
        try:
            self.conns[i].mav.send(msg)
        except Exception as e:
            log.warning("%s: send failed: %s", self.urls[i], e)
            return
        if self.tlog:
            self.tlog.write(msg.get_msgbuf())

    def send(self, sysid: int, msg) -> bool:
        """Send to one vehicle on its link; False if it was never heard (nothing sent)."""
        i = self.route.get(sysid)
        if i is None:
            return False
        self._send_on(i, msg)
        return True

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
        if getattr(self, "tlog", None):
            self.tlog.close()
            self.tlog = None
