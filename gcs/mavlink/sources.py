"""Source pinning: each vehicle is bound to the link and address its first autopilot heartbeat came from.

A source is (link index, peer address): the address is the UDP sender's (host, port), None on TCP and
serial links (one peer per link). Frames claiming a pinned sysid from any other source are foreign: dropped
and counted (``foreign``). A vehicle that really moves (a second radio) is re-pinned by an autopilot
heartbeat from its new source once nothing has come from the old one for ``quiet_s``; the move is logged.
Its first source wins it back with any frame (also logged): a forger who took it over during an outage, or
while a simulator stalled, holds it only until it is heard again where it was first. Frames of a sysid not
pinned yet pass (nothing to compare them with).

Two sources both speaking for one sysid as its autopilot (an autopilot heartbeat from a second source while
the pinned one is not quiet) are a conflict, kept in ``conflicts``: two aircraft with the same SYSID_THISMAV /
MAV_SYS_ID, or a peer forging it. The mission arms no vehicle in conflict.

Without signing this is what keeps a peer elsewhere on the network from speaking for a vehicle; a peer that
shares the vehicle's source (its router, its radio link) is left to the plausibility gate and to signing.
"""
import logging

from .refusals import Refusals

log = logging.getLogger(__name__)


class Sources:
    def __init__(self, sysids, quiet_s: float, name=str):
        self.sysids = set(sysids)
        self.quiet_s = quiet_s
        self.name = name                               # source → text for the log
        self.pinned: dict[int, tuple] = {}             # sysid → source
        self.first: dict[int, tuple] = {}              # sysid → the source it was first pinned to
        self.heard: dict[int, float] = {}              # sysid → when its pinned source last spoke
        self.foreign = Refusals("frame from a foreign source")
        self.conflicts: dict[int, str] = {}           # sysid → the two sources heard, as text

    def accept(self, sysid: int, source: tuple, heartbeat: bool, now: float) -> bool:
        """Whether a frame from ``source`` may speak for ``sysid`` (heartbeat: from its autopilot, component 1)."""
        pin = self.pinned.get(sysid)
        if pin == source:
            self.heard[sysid] = now
            return True
        if sysid not in self.sysids:
            return True
        if pin is None:
            if heartbeat:
                self.pinned[sysid] = self.first[sysid] = source
                self.heard[sysid] = now
                log.info("vehicle %d: pinned to %s", sysid, self.name(source))
            return True
        quiet = now - self.heard[sysid]
        if source == self.first[sysid] or (heartbeat and quiet >= self.quiet_s):
            log.warning("vehicle %d: %s %s (%s quiet for %.1f s)", sysid,
                        "back on its first source," if source == self.first[sysid] else "moved to", self.name(source),
                        self.name(pin), quiet)
            self.pinned[sysid], self.heard[sysid] = source, now
            return True
        if heartbeat and sysid not in self.conflicts:
            self.conflicts[sysid] = f"{self.name(pin)} and {self.name(source)}"
            log.warning("vehicle %d: autopilot heartbeats from two sources: %s", sysid, self.conflicts[sysid])
        self.foreign.add(sysid, now, f"from {self.name(source)}, pinned to {self.name(pin)}")
        return False

    def addresses(self, link: int) -> set:
        """The peer addresses pinned on one link."""
        return {addr for i, addr in self.pinned.values() if i == link and addr is not None}
