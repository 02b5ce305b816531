"""Source pinning on a real udpin link (gcs.mavlink.links + sources): a vehicle is bound to the address its
first autopilot heartbeat came from; the same sysid from another address is dropped and counted, and is not
answered; the vehicle moves only after its old source has been quiet, and its first source wins it back; each
datagram's frames are known by their sender. Keyed (--require-signed), even frames from the vehicle's own address
are taken only signed with the key, and once."""
import asyncio
import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import free_port
from gcs.mavlink import signing
from gcs.mavlink.links import Links

QUIET_S = 0.3


def encoder(key=None):
    mav = mavlink.MAVLink(None, 1, 1)
    if key is not None:
        signing.setup(mav, key, None)
    return mav


def reader(links):
    """What the loop's reader does once the socket is readable."""
    def read():
        time.sleep(0.05)
        links._readable(0)
    return read


class Peer:
    """A UDP socket speaking MAVLink as sysid 1, as a vehicle (or a forger of it) would."""

    def __init__(self, port, key=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.to = ("127.0.0.1", port)
        self.mav = encoder(key)

    def frame(self, kind, mav=None):
        mav = mav or self.mav
        m = (mav.heartbeat_encode(2, 3, 0, 0, 4) if kind == "heartbeat" else
             mav.global_position_int_encode(1000, 0, 0, 0, 0, 0, 0, 0, 0))
        return m.pack(mav)

    def send(self, *kinds, tail=b"", mav=None):
        self.sock.sendto(b"".join(self.frame(k, mav) for k in kinds) + tail, self.to)

    def heard(self) -> list:
        got, parser = [], mavlink.MAVLink(None)
        try:
            while True:
                got += parser.parse_buffer(self.sock.recv(65535)) or []
        except (socket.timeout, BlockingIOError):
            return got


def test_a_vehicle_is_pinned_to_its_first_source_and_moves_only_after_it_went_quiet(caplog):
    port = free_port()
    links = Links([f"udpin:127.0.0.1:{port}"], pin_sysids=[1], quiet_s=QUIET_S)
    got, loop = [], asyncio.new_event_loop()
    links.attach(loop, lambda m, i: got.append((m.get_type(), links.conns[i].sender[1])))
    vehicle, forger = Peer(port), Peer(port)
    vehicle_port, forger_port = vehicle.sock.getsockname()[1], forger.sock.getsockname()[1]
    read = reader(links)
    try:
        vehicle.send("heartbeat", "position", tail=b"\xfd\x09\x00")        # two frames, then a partial one
        read()
        assert got == [("HEARTBEAT", vehicle_port), ("GLOBAL_POSITION_INT", vehicle_port)]
        assert links.bad_frames == 1
        forger.send("heartbeat")
        forger.send("position")
        vehicle.send("position")                                            # both in the socket at once
        read()
        assert got[2:] == [("GLOBAL_POSITION_INT", vehicle_port)]
        assert links.sources.foreign.counts == {1: 2}
        assert "frame from a foreign source refused" in caplog.text        # the burst's first is logged
        links.send(1, links.mav.heartbeat_encode(6, 8, 0, 0, 4))
        assert [m.get_type() for m in vehicle.heard()] == ["HEARTBEAT"] and forger.heard() == []
        time.sleep(QUIET_S)                                                 # the vehicle's old source falls quiet
        forger.send("position")
        read()
        assert links.sources.foreign.counts == {1: 3}                       # a move needs an autopilot heartbeat
        forger.send("heartbeat", "position")
        read()
        assert got[3:] == [("HEARTBEAT", forger_port), ("GLOBAL_POSITION_INT", forger_port)]
        assert "vehicle 1: moved to" in caplog.text
        vehicle.send("position")                                            # its first source wins it back
        forger.send("position")
        read()
        assert got[5:] == [("GLOBAL_POSITION_INT", vehicle_port)] and links.sources.foreign.counts == {1: 4}
        assert "vehicle 1: back on its first source" in caplog.text
    finally:
        links.close()
        loop.close()
        vehicle.sock.close()
        forger.sock.close()


def test_keyed_even_the_vehicles_own_address_is_taken_only_signed_with_the_key_and_once():
    key, port = b"k" * 32, free_port()
    links = Links([f"udpin:127.0.0.1:{port}"], signing_key=key, require_signed=True, pin_sysids=[1])
    got, loop = [], asyncio.new_event_loop()
    links.attach(loop, lambda m, i: got.append(m.get_type()))
    vehicle, read = Peer(port, key), reader(links)
    try:
        vehicle.send("heartbeat", "position")
        read()
        assert got == ["HEARTBEAT", "GLOBAL_POSITION_INT"] and links.bad_frames == 0
        replay = vehicle.frame("position")
        vehicle.sock.sendto(replay, vehicle.to)
        vehicle.sock.sendto(replay, vehicle.to)                             # the same signed frame again
        vehicle.send("position", mav=encoder(b"x" * 32))                    # signed with another key
        vehicle.send("position", mav=encoder())                             # unsigned
        read()
        assert got[2:] == ["GLOBAL_POSITION_INT"] and links.bad_frames == 3
    finally:
        links.close()
        loop.close()
        vehicle.sock.close()


def test_the_unsigned_link_warning_is_given_for_a_reachable_address_and_not_on_loopback(caplog):
    for host, warned in (("127.0.0.1", False), ("localhost", False), ("0.0.0.0", True)):
        caplog.clear()
        links = Links([f"udpin:{host}:{free_port()}"], pin_sysids=[1])
        links.close()
        assert ("network link without signing" in caplog.text) == warned, (host, caplog.text)
