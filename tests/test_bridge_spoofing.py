"""Telemetry the bridge can trust without a key (no signing anywhere): a hostile peer forges GLOBAL_POSITION_INT
for every vehicle at ~300 datagrams/s, 700–1,100 m from where each really is, from the formation's start to the end
(before the arming a forger is a second source, and nothing it claims is armed: test_bridge_boot), while a
real GPS glitch (vehicle_sim --gps-glitch) throws one vehicle's reported position 200 m. The forger sits on the
path, as a router would (``SpoofingRelay``), so it knows every vehicle's latest position and clock and stamps its
forgeries just after them. Two flights: forgeries from another address than the vehicles' (source pinning drops
them) and from the vehicles' own address (the plausibility gate alone refuses them). Judged from vehicle_sim's
ground truth: the mission completes safely, the bridge's view never jumps and never leaves the truth, and the
counters in metrics.json say what was refused."""
import pytest

from bridge_harness import assert_safe_and_complete
from spoofing import fly_spoofed, view_against_truth

VEHICLES = 5
GLITCHED = 3
GLITCH = ["--gps-glitch", f"{GLITCHED}@40"]     # 40 s after arming, in the formation phase


def check_flight(r, relay):
    bridge = r["bridge"]["bridge"]
    implausible = {int(k): v for k, v in bridge["implausible_fixes"].items()}
    foreign = {int(k): v for k, v in bridge["foreign_source_frames"].items()}
    step, jump, off = view_against_truth(r)
    print({"sent": relay.sent, "sent_while_bridge_spoke": relay.sent_while_bridge_spoke, "implausible": implausible,
           "foreign": foreign, "step_m": step, "jump_m": jump, "off_truth_m": off, "answered": relay.answered})
    assert (GLITCHED, "glitch") in r["events"] and (GLITCHED, "recovers") in r["events"]
    assert "network link without signing" not in r["log"]     # loopback: nobody else can reach it
    assert_safe_and_complete(r)
    assert jump <= 30.0, (step, jump)           # never a jump: the forgeries were 700 m away, the glitch 200 m
    assert off < 100.0, off                     # and no tick ever guided from one
    return implausible, foreign


@pytest.mark.slow
def test_forgeries_from_another_address_are_dropped_by_source_pinning(procs, tmp_path):
    r, relay = fly_spoofed(procs, tmp_path, foreign=True, vehicles=VEHICLES, sim_extra=GLITCH)
    implausible, foreign = check_flight(r, relay)
    sent, spoke = relay.sent["positions"] + relay.sent["heartbeats"], relay.sent_while_bridge_spoke
    assert spoke > 2000 and relay.sent["heartbeats"] > 0.15 * sent
    assert "vehicle 1: frame from a foreign source refused" in r["log"]
    assert implausible[GLITCHED] >= 5                                   # the glitch's fixes (1 s at 10 Hz)
    # A forged heartbeat takes a vehicle whose source was quiet for --stale s (at 20x a 75 ms stall of a loaded
    # simulator); the vehicle's next frame from its first source takes it back. Each such theft is logged.
    thefts = r["log"].count("moved to")
    assert r["log"].count("back on its first source") == thefts
    if thefts:
        print(f"{thefts} theft(s) during a quiet source, each undone")
        assert 0.5 * spoke <= sum(foreign.values()) <= sent, (spoke, foreign)
        return
    # a starved bridge's socket overflows (the kernel drops datagrams, forgeries and telemetry alike)
    assert 0.8 * spoke <= sum(foreign.values()) <= sent and min(foreign.values()) > 0, (spoke, foreign)
    assert relay.answered == 0                  # nothing the bridge sends goes to the forger
    # none reached the gate: it refused only the glitch's fixes, and no real one
    assert all(n == 0 for s, n in implausible.items() if s != GLITCHED), implausible


@pytest.mark.slow
def test_forgeries_from_the_vehicles_own_address_are_refused_by_the_gate(procs, tmp_path):
    r, relay = fly_spoofed(procs, tmp_path, foreign=False, vehicles=VEHICLES, sim_extra=GLITCH)
    implausible, foreign = check_flight(r, relay)
    sent, spoke = relay.sent["positions"], relay.sent_while_bridge_spoke
    assert spoke > 2000 and relay.sent["heartbeats"] == 0
    assert all(n == 0 for n in foreign.values()), foreign
    refused = sum(implausible.values())         # the forgeries, and the glitch's ~10 fixes
    assert 0.8 * spoke <= refused <= sent + 20, (spoke, implausible)
    assert min(implausible.values()) > 0.8 * spoke / VEHICLES, (spoke, implausible)
    assert "from the last accepted fix" in r["log"]
