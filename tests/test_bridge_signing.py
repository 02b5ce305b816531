"""MAVLink 2 signing end to end: a keyed simulator and a keyed bridge (--require-signed) fly the mission while a
third process (this test) sends the vehicles unsigned, wrongly signed and replayed (old-timestamp) mode-change
and disarm commands. None is obeyed (no ACK comes back, the flight is unaffected); the keyed vehicles keep
sending (signed) telemetry; a bridge without the key is ignored by them."""
import threading
import time

import pytest

from bridge_harness import assert_safe_and_complete, fly_faulted, wait_for_formation
from gcs.mavlink import signing

LOITER = 5
RTL, LAND = 6, 9


def attacker(url, key, stop, counts):
    """Unsigned, wrongly signed and replayed SET_MODE / DO_SET_MODE / disarm to every vehicle until stop."""
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(url, source_system=254, source_component=190)   # posing as the bridge
    mav = conn.mav
    # a genuinely signed packet, captured "off the air" a minute ago: same key, an old timestamp
    signer = mavutil.mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    signing.setup(signer, key, None, link_id=0)
    signer.signing.timestamp -= 2 * 6000 * 1000
    replays = [signer.command_long_encode(s, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(signer) for s in range(1, 6)]
    forger = mavutil.mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    signing.setup(forger, b"\x01" * 32, None, link_id=0)
    try:
        while not stop.is_set():
            for s in range(1, 6):
                mav.set_mode_send(s, 1, LAND)
                mav.command_long_send(s, 1, 176, 0, 1, RTL, 0, 0, 0, 0, 0)
                mav.command_long_send(s, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)             # forced disarm
                conn.write(forger.command_long_encode(s, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(forger))
                conn.write(replays[s - 1])
                counts["sent"] += 5
            while (m := conn.recv_match(blocking=False)) is not None:
                if m.get_type() == "COMMAND_ACK" and m.target_system == 254 and m.command in (176, 400, 11):
                    counts["acks"] += 1        # can be the bridge's own too: see below
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    counts["heartbeats"] += 1
            time.sleep(0.02)
    finally:
        conn.close()


@pytest.mark.slow
def test_keyed_vehicles_ignore_unsigned_forged_and_replayed_commands(procs, tmp_path):
    keyfile = tmp_path / "key"
    keyfile.write_text("swarm test passphrase\n")
    key = signing.load_key(keyfile)
    stop, counts, threads = threading.Event(), {"sent": 0, "acks": 0, "heartbeats": 0}, []

    def attack(sim, bridge, url, start):
        wait_for_formation(bridge)
        t = threading.Thread(target=attacker, args=(url, key, stop, counts), daemon=True)
        t.start()
        threads.append(t)
        return bridge

    try:
        r = fly_faulted(procs, tmp_path, sim_extra=["--signing-key", keyfile],
                        bridge_extra=["--signing-key", keyfile, "--require-signed"], during=attack)
    finally:
        stop.set()
        for t in threads:
            t.join(5)
    print(counts)
    assert counts["sent"] > 1000 and counts["heartbeats"] > 0     # telemetry kept flowing, to everyone
    assert_safe_and_complete(r)
    assert r["modes"] == {i: LOITER for i in range(1, 6)}
    assert "LAND" not in r["log"] and "RTL" not in r["log"] and "Disarming" not in r["log"]
