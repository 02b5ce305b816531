"""MAVLink connections: one place opens sockets, parses incoming bytes per connection and routes each
message to the vehicles on that link by target_system (0 = all). Garbage is dropped and logged.

A link may have a radio (``vehicle_sim.radio``, ``--radio``): then every frame each way waits for its air time
first, and the ground radio's RADIO_STATUS reports reach the ground as a SiK radio injects them.

Kinds: ``udpout:HOST:PORT`` (send to a ground station or router), ``udpin:HOST:PORT`` (bind; answer every
peer heard from), ``tcpin:HOST:PORT`` (listen; every accepted client hears everything). Port 0 binds a free
port; ``address`` tells which.
"""
import logging
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink import signing
from gcs.mavlink.links import forget_partial_frame

from .faults import Channel
from .radio import GROUND, Radio

log = logging.getLogger(__name__)
MAX_DATAGRAM = 65535
SIK_SYSID, SIK_COMPID = ord("3"), ord("D")      # SiK's RADIO_SOURCE_SYSTEM/COMPONENT, "3D" for 3DR: 51, 68
SIK_RSSI, SIK_NOISE = 200, 40                   # a strong link's signal and noise (SiK units, about 2 per dB)


def is_heartbeat(frame: bytes) -> bool:
    """SiK's check_response: a MAVLink 1 or 2 frame that looks like a HEARTBEAT (message id 0)."""
    if frame[:1] == b"\xfd":
        return len(frame) > 9 and frame[1] <= 9 and frame[7:10] == b"\0\0\0"
    return frame[:1] == b"\xfe" and len(frame) > 5 and frame[1] == 9 and frame[5] == 0


def _parser(key=None):
    """A per-connection parser; keyed, it drops unsigned (but RADIO_STATUS), badly signed and replayed packets."""
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    if key is not None:
        signing.setup(p, key, signing.radio_status_only, sign_outgoing=False)
    return p


class Link:
    """Base: vehicles, fault channels both ways, parsing and routing. Subclasses move bytes."""

    def __init__(self, url: str, channel_out: Channel, channel_in: Channel):
        self.url, self.out, self.inb = url, channel_out, channel_in
        self.vehicles = []
        self._routes, self._routes_of, self._routes_dirty = {}, None, True
        self.now_s = 0.0
        self.bad_packets = 0
        self.datagrams = False       # True: every read is whole frames (UDP)
        self._key = None
        self.radio = None
        self.lowest_txbuf = 100      # the lowest free buffer the radio reported to the ground, %

    def fit_radio(self, bitrate_bps, buffer_b, ecc) -> None:
        """Every frame through a radio (``vehicle_sim.radio``): the ground's, and one per vehicle of the link;
        the ground's reports to the ground as a SiK radio does."""
        self.radio = Radio(bitrate_bps, 1 + len(self.vehicles), buffer_b, ecc, self._framed)
        self._radio_of = {v: k + 1 for k, v in enumerate(self.vehicles)}
        self.sik = mavlink.MAVLink(None, srcSystem=SIK_SYSID, srcComponent=SIK_COMPID)

    def _framed(self, radio, items) -> None:
        """The ground radio puts a HEARTBEAT from the ground on the air: it reports to the ground (SiK's
        MAVLink_report, unsigned, on the ground's side of the radio: no air time, no loss)."""
        if radio == GROUND and any(is_heartbeat(data) for data, _ in items):
            txbuf = self.radio.free_percent(GROUND)
            self.lowest_txbuf = min(self.lowest_txbuf, txbuf)
            status = self.sik.radio_status_encode(SIK_RSSI, SIK_RSSI, txbuf, SIK_NOISE, SIK_NOISE,
                                                  min(self.out.dropped, 0xFFFF), 0)
            self.transmit(status.pack(self.sik))

    @property
    def signing_key(self):
        return self._key

    @signing_key.setter
    def signing_key(self, key):
        """Key every parser of this link (set before any client connects)."""
        self._key = key
        if getattr(self, "parser", None) is not None:
            self.parser = _parser(key)

    def send(self, buf: bytes, vehicle=None) -> None:
        if self.radio is not None:
            self.radio.push(self._radio_of[vehicle], self.now_s, bytes(buf), len(buf))
        else:
            self._out(self.now_s, buf)

    def _out(self, t_s, buf):
        if self.out.passthrough:
            self.transmit(buf)
        else:
            self.out.push(t_s, bytes(buf))

    def received(self, data: bytes, parser, t_s: float) -> None:
        if self.radio is not None:
            self.radio.push(GROUND, t_s, (data, parser), len(data))
        else:
            self._in(data, parser, t_s)

    def _in(self, data, parser, t_s):
        if self.inb.passthrough:
            self._dispatch(data, parser, t_s)
        else:
            self.inb.push(t_s, data, parser)

    def deliver_due(self, t_s: float) -> None:
        self.now_s = t_s
        if self.radio is not None:
            for end_s, radio, item in self.radio.pop_due(t_s):
                if radio == GROUND:
                    self._in(*item, end_s)
                else:
                    self._out(end_s, item)
        for buf, _ in self.out.pop_due(t_s):
            self.transmit(buf)
        for data, parser in self.inb.pop_due(t_s):
            self._dispatch(data, parser, t_s)

    @property
    def next_due_s(self) -> float:
        return min(self.out.next_due_s, self.inb.next_due_s,
                   self.radio.next_due_s if self.radio is not None else float("inf"))

    def radio_summary(self) -> str | None:
        """What the radio carried and dropped, one line (None without a radio)."""
        r = self.radio
        if r is None:
            return None
        t, up, down = max(self.now_s, 1e-9), r.aired_b[GROUND], sum(r.aired_b) - r.aired_b[GROUND]
        return (f"{self.url}: radio carried {up / t:.0f} B/s up, {down / t:.0f} B/s down (saturated: "
                f"{r.capacity_b_s():.0f} one way, {r.capacity_b_s(both_ways=True):.0f} in turns) over {t:.1f} s; "
                f"dropped {r.dropped[GROUND]} frames up, {sum(r.dropped) - r.dropped[GROUND]} down (vehicles' "
                f"radios: {', '.join(map(str, r.dropped[1:]))}); lowest txbuf reported {self.lowest_txbuf} %")

    def _dispatch(self, data, parser, t_s):
        try:
            messages = parser.parse_buffer(data) or []
        except Exception as e:                 # pymavlink raises on some malformed frames
            self.bad_packets += 1
            log.warning("%s: dropped unparseable bytes (%s)", self.url, e)
            return
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.bad_packets += 1
                log.debug("%s: dropped bad data: %s", self.url, getattr(msg, "reason", ""))
                continue
            target = getattr(msg, "target_system", 0)
            src = msg.get_srcSystem() if msg.get_srcComponent() == 1 else None
            for v in (self.vehicles if target == 0 else self._by_sysid().get(target, ())):
                if v.sysid != src:                   # not a vehicle's own message echoed back
                    try:
                        v.handle(msg, t_s)
                    except Exception:                # a bug must not take down the other vehicles
                        log.exception("vehicle %d: failed handling %s", v.sysid, msg.get_type())
        if self.datagrams and forget_partial_frame(parser):
            self.bad_packets += 1
            log.debug("%s: dropped a partial frame", self.url)

    def _by_sysid(self) -> dict:
        """sysid → the link's vehicles with it (routing in O(1) rather than a scan of every vehicle);
        rebuilt when the vehicles or one of their sysids (SYSID_THISMAV by PARAM_SET) change."""
        if self._routes_dirty or self._routes_of is not self.vehicles:
            key, self._routes_of = [v.sysid for v in self.vehicles], self.vehicles
            self._routes = {}
            for v, sysid in zip(self.vehicles, key):
                self._routes.setdefault(sysid, []).append(v)
            self._routes_dirty = False
        return self._routes

    def sysids_changed(self) -> None:
        self._routes_dirty = True

    # subclasses
    def transmit(self, buf: bytes) -> None:
        raise NotImplementedError

    def register(self, selector) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class UdpLink(Link):
    """udpout (fixed peer) or udpin (bind, reply to every peer heard from)."""

    def __init__(self, url, host, port, bind: bool, channel_out, channel_in):
        super().__init__(url, channel_out, channel_in)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.parser = _parser()
        self.datagrams = True
        if bind:
            self.sock.bind((host, port))
            self.peers = []
        else:
            self.sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "", 0))
            self.peers = [(host, port)]
        self.address = self.sock.getsockname()

    def register(self, selector):
        selector.register(self.sock, 1, self._readable)

    def _readable(self, t_s):
        while True:
            try:
                data, peer = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:                 # ICMP port unreachable from a peer not yet listening
                log.debug("%s: %s", self.url, e)
                return
            if peer not in self.peers:
                self.peers.append(peer)
            self.received(data, self.parser, t_s)

    def transmit(self, buf):
        for peer in self.peers:
            try:
                self.sock.sendto(buf, peer)
            except OSError as e:
                log.debug("%s: send to %s failed: %s", self.url, peer, e)

    def close(self):
        self.sock.close()


class TcpServerLink(Link):
    def __init__(self, url, host, port, channel_out, channel_in):
        super().__init__(url, channel_out, channel_in)
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(8)
        self.server.setblocking(False)
        self.address = self.server.getsockname()
        self.clients = {}                        # socket → parser
        self.selector = None

    def register(self, selector):
        self.selector = selector
        selector.register(self.server, 1, self._accept)

    def _accept(self, t_s):
        try:
            client, peer = self.server.accept()
        except (BlockingIOError, InterruptedError):
            return
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.clients[client] = _parser(self.signing_key)
        self.selector.register(client, 1, lambda t, c=client: self._readable(c, t))
        log.info("%s: client %s connected", self.url, peer)

    def _readable(self, client, t_s):
        try:
            data = client.recv(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(client)
            return
        self.received(data, self.clients[client], t_s)

    def _drop(self, client):
        self.selector.unregister(client)
        self.clients.pop(client, None)
        client.close()

    def transmit(self, buf):
        for client in list(self.clients):
            try:
                client.send(buf)             # a slow client loses data rather than stalling the sim
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._drop(client)

    def close(self):
        for client in list(self.clients):
            client.close()
        self.server.close()


def open_link(url: str, channel_out: Channel, channel_in: Channel) -> Link:
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"expected udpout:HOST:PORT, udpin:HOST:PORT or tcpin:HOST:PORT, got {url!r}")
    if kind in ("udpout", "udpin", "udp"):
        return UdpLink(url, host, int(port), kind != "udpout", channel_out, channel_in)
    if kind == "tcpin":
        return TcpServerLink(url, host, int(port), channel_out, channel_in)
    raise ValueError(f"unknown link kind {kind!r} in {url!r}")
