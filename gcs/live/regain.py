"""A vehicle the ground's own lateness dropped out of its guided mode is put back (PX4's offboard loss).

At preflight PX4 gets COM_OF_LOSS_T = the hold the safety filter checks and COM_OBL_RC_ACT = 5: a setpoint not
followed by another within that time and it falls back to Hold, braking to hold its position (the filter's stop
backup). Where the ground caused it — it left OFFBOARD for Hold while the setpoints sent to it had a gap of about
COM_OF_LOSS_T (a late tick, a stalled or starved bridge, a vehicle gone stale meanwhile) — it is streamed the stop
setpoint (zero velocity at its altitude) and, after its proof of life (``proof_of_life_s``) of them, asked for OFFBOARD
again, once per ``retry_s`` until it is back. PX4's fallback clears by itself at the first setpoint again (its mode
intended is still OFFBOARD: commander failsafe.cpp), so every vehicle of the formation in Hold gets the stop setpoint:
one the link's losses put there (the ground was in time, the setpoints were lost) is back at the first that arrives,
one a pilot put there stays (a mode asked for is the one intended). The request covers a firmware that does not
clear by itself; a drop while the setpoints were sent in time, or into another mode, is never fought with one.
"""
import logging

log = logging.getLogger(__name__)
LATE_FRACTION = 0.75      # a gap of this share of the setpoint timeout or more: the ground was late
SEEN_WITHIN_S = 2.0       # a gap that ended this long before the drop was heard of still explains it (1 Hz heartbeats)
RETURN_S = 5.0            # one being put back counts for the arrival this long (a deaf one is not waited for)


def longest_gap_s(sent_at, now: float, within_s: float = SEEN_WITHIN_S) -> float:
    """The longest time without a setpoint among those sent (ground times, oldest first: ``setpoints_at``) that
    lasted until now or ended within_s before it."""
    times = [*sent_at, now]
    return max((b - a for a, b in zip(times, times[1:]) if b >= now - within_s), default=0.0)


class Regain:
    """The vehicles being put back in their guided mode, and how often each was."""

    def __init__(self, timeout_s: float, retry_s: float):
        self.timeout_s, self.retry_s = timeout_s, retry_s
        self.since = {}                     # sysid → (ground time it was found out, when to ask next)
        self.count = {}                     # sysid → times it was

    def lost(self, ap, now: float) -> str | None:
        """``ap`` just left its guided mode: the note if the ground caused it (it is then put back), else None."""
        gap_s = longest_gap_s(ap.setpoints_at, now)
        if ap.lost_guided_mode is None or ap.mode != ap.lost_guided_mode or gap_s < LATE_FRACTION * self.timeout_s:
            return None
        self.since[ap.sysid] = (now, now + ap.proof_of_life_s)
        self.count[ap.sysid] = self.count.get(ap.sysid, 0) + 1
        return (f"vehicle {ap.sysid}: {ap.guided_mode.lower()} lost after {gap_s:.1f} s without a setpoint: "
                f"holding, back to {ap.guided_mode}")

    def returning(self, sysid: int, now: float) -> bool:
        """Being put back for at most ``RETURN_S``: expected back, so it counts for the arrival."""
        found = self.since.get(sysid)
        return found is not None and now - found[0] <= RETURN_S

    def back(self, sysid: int) -> bool:
        """It is in its guided mode again: True if it was being put back."""
        return self.since.pop(sysid, None) is not None

    def tick(self, now: float, autopilots: dict, unguided, alt_m: float, ask) -> None:
        """Every vehicle of ``unguided`` in the mode its timeout leaves it in gets the stop setpoint: one that fell
        there for want of setpoints (the ground late, or the link losing them) flies its guided mode again by
        itself at the first (PX4: the mode intended is still OFFBOARD), one put there by a pilot ignores it. Those
        the ground's lateness put out are, once the proof of life is streamed, also asked for their guided mode,
        every retry_s until they are back; one moved to another mode meanwhile (a pilot) is left there."""
        for sysid in unguided:
            ap = autopilots[sysid]
            if ap.lost_guided_mode is not None and ap.mode == ap.lost_guided_mode:
                ap.send_wait(alt_m)
        for sysid, (found, ask_at) in list(self.since.items()):
            ap = autopilots[sysid]
            if ap.mode != ap.lost_guided_mode:
                log.info("vehicle %d: in %s, no longer put back in %s", sysid, ap.mode, ap.guided_mode)
                del self.since[sysid]
            elif now >= ask_at:
                ask(ap)
                self.since[sysid] = (found, now + self.retry_s)
