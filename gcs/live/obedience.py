"""Whether each vehicle flies what it is told: a vehicle that reports but does not obey (its uplink lost while
the downlink works, a pilot flying it, a firmware that ignores the command) is found by its motion.

Every CHECK_S the state each vehicle was seen in WINDOW_S ago is flown on through the setpoints it was given since
(``model.Delay``: Eq. 14–15 and Eq. 1 within the envelope, after the response lag), and its velocity then compared
with the one it reports now; never across a late formation tick (``forget``), whose setpoints the vehicles flew for
as long as nobody knows, braking at their timeout (the shortfall check below spans those that held them briefly,
for ``brakes``). A vehicle that obeys stays within what the model misses of its autopilot; one that leaves it by
more than ``tolerance_m_s`` at FLAG_CHECKS checks in a row is uncontrolled. So is one that flies much less than it
is told (``flown_part``: its displacement and its speed both less than a tenth of the model's, while every setpoint
in effect over the window asked for at least TOLD_M_S and V_min) at SHORT_CHECKS checks in a row: a deaf copter
hovering while told to fly slower than the tolerance. An obeying copter comes closest while it reverses (its
velocity slews through zero where the model turns at speed: 0.26 of it, ``tests/test_obedience.py``) and on a busy
host whose late ticks brake it at its GUID_TIMEOUT (0.21, up to 1448 late ticks a flight), a plane never does (its
speed band keeps it above half of the model's). A vehicle obeys again after REJOIN_CHECKS checks within half the
tolerance and not short, twice as many each time it was found again (a deaf copter hovers at its own setpoint
timeout, just as one told to hold does: it would rejoin and be found again every few seconds). The live mission
then stops trusting it to run the safety filter's rule (it is avoided as a vehicle nobody steers: along its nose,
d_safety away, ``formation.from_telemetry``) and tells it to hold (a copter a zero velocity, a plane its backup
loiter), the command it is judged against until it obeys again."""
from collections import deque

import numpy as np

from ..guidance import model
from ..guidance.envelope import Envelope

WINDOW_S = 3.0                   # each check flies the model over this long
CHECK_S = 0.5
FLAG_CHECKS, REJOIN_CHECKS = 10, 4
TOLD_M_S = 1.0                   # told at least this fast (and V_min) over a whole window, a vehicle that
SHORT = 0.1                      # flies less than this part of the model's motion falls short,
SHORT_CHECKS = 4                 # at this many checks in a row: uncontrolled
FORGET_HELD_S = 0.5              # a late tick that held the setpoints longer: no check spans it
MAX_DOUBLINGS = 5                # of the checks to rejoin: at most 64 (32 s)


def tolerance_m_s(envelope: Envelope, stops):
    """How far an obeying autopilot's velocity strays from the model's after WINDOW_S: the response lag's
    share of its acceleration (the model's dead time is only approximately the firmware's lag, a_max·τ at most)
    and a third of its top speed (half for an aircraft that cannot stop: the model's turn drifts from a plane's
    bank-limited one by up to 20 m/s on ArduPlane SITL over 3 s, at single checks), at least 3 m/s; per vehicle,
    stops (N,) saying which can."""
    share = np.where(stops, 1.0 / 3.0, 0.5)
    return np.maximum(3.0, share * envelope.speed_max_m_s + 0.5 * min(envelope.max_accel_m_s2(), 5.0)
                      * envelope.response_lag_s)


class Obedience:
    """The checks over the formation's columns (N,); ``check`` returns what changed."""

    def __init__(self, envelope: Envelope, k_psi_1_s: float, k_v_1_s: float, dt_s: float, stops, brakes=None):
        """stops (N,): which of the columns can stop (a multirotor); brakes (N,): whose setpoint timeout is a brake
        it leaves at the next setpoint (ArduCopter's GUIDED; not a PX4's offboard loss, a mode change), which the
        shortfall check spans short late ticks of (``forget``)."""
        self.envelope, self.k_psi, self.k_v, self.dt = envelope, k_psi_1_s, k_v_1_s, dt_s
        self.tolerance_m_s = tolerance_m_s(envelope, np.asarray(stops, dtype=bool))
        n = len(self.tolerance_m_s)
        self.seen = deque()                       # (t, State) every CHECK_S
        self.off = np.zeros(n, dtype=int)         # consecutive checks beyond the tolerance
        self.on = np.zeros(n, dtype=int)          # consecutive checks within half of it
        self.uncontrolled = np.zeros(n, dtype=bool)
        self.found = np.zeros(n, dtype=int)       # how often each was found uncontrolled
        self.worst_m_s = np.zeros(n)              # the largest error of each while it counted as obeying
        self.short = np.zeros(n, dtype=int)       # consecutive checks falling short
        self.least_part = np.full(n, np.inf)      # the least part of the told motion flown while obeying
        self.told_m_s = max(TOLD_M_S, float(np.max(envelope.speed_min_m_s)))
        self.late_at = -np.inf                    # the last late tick
        self.brakes = np.zeros(n, dtype=bool) if brakes is None else np.asarray(brakes, dtype=bool)

    def forget(self, now: float, held_s: float) -> None:
        """A late tick at now, its predecessor's setpoints held held_s (vehicle time): the states seen so far are
        no start for the velocity check, nor for the shortfall check but of the vehicles that ``brakes``, and past
        FORGET_HELD_S for none. A shorter hold braked such a copter at its setpoint timeout (two periods as the
        bridge sets it) for at most 0.25 s, 0.24 m lost at 10 m/s (vehicle_sim's firmware-like ArduCopter),
        nothing to the shortfall check: a busy host late every second or so still finds a deaf copter. PX4s held
        at COM_OF_LOSS_T over many short late ticks flew 0.19 of the model's motion, and left the velocity
        tolerance at ten checks in a row."""
        self.late_at = now
        if held_s > FORGET_HELD_S:
            self.seen.clear()

    def check(self, now: float, state: model.State, heard, pending: model.Delay, hovering) -> list:
        """At a formation tick: the state seen (N,), whom it holds a fresh sample of (heard (N,)), the setpoints
        given (pending), and whom it tells to hover (N,: an uncontrolled vehicle that can, judged by its speed,
        which the model's band may not reach down to). → [(column, uncontrolled now, error m/s, part of the told
        motion flown where it was found short or None, how often found uncontrolled)] for those that changed."""
        if self.seen and now - self.seen[-1][0] < CHECK_S:
            return []
        self.seen.append((now, state, np.asarray(heard, dtype=bool)))
        while len(self.seen) > 1 and now - self.seen[1][0] >= WINDOW_S:
            self.seen.popleft()
        then, old, heard_then = self.seen[0]
        if now - then < WINDOW_S - 1e-9:
            return []
        heard, hovering = heard_then & self.seen[-1][2], np.asarray(hovering, dtype=bool)
        e = self.envelope
        flown = pending.caught_up(old, now, np.full(len(self.off), now - then), e, self.k_psi, self.k_v, self.dt)
        error = np.where(hovering, state.speed_m_s, np.abs(speed_vector(flown) - speed_vector(state)))
        part = flown_part(old, flown, state)
        checked = heard & (then >= self.late_at)           # no late tick within the window
        told = (checked | heard & self.brakes) & ~hovering & (pending.slowest(then, now) >= self.told_m_s)
        obeying = heard & ~self.uncontrolled
        self.worst_m_s = np.where(obeying & checked, np.maximum(self.worst_m_s, error), self.worst_m_s)
        self.least_part = np.where(obeying & told, np.minimum(self.least_part, part), self.least_part)
        short = told & (part < SHORT)
        off, on = checked & (error > self.tolerance_m_s), checked & (error <= 0.5 * self.tolerance_m_s) & ~short
        self.off = np.where(off, self.off + 1, np.where(checked, 0, self.off))
        self.on = np.where(on, self.on + 1, np.where(checked | short, 0, self.on))
        self.short = np.where(short, self.short + 1, 0)
        flag = ~self.uncontrolled & ((self.off >= FLAG_CHECKS) | (self.short >= SHORT_CHECKS))
        clear = self.uncontrolled & (self.on >= REJOIN_CHECKS * 2 ** np.clip(self.found - 1, 0, MAX_DOUBLINGS))
        self.found += flag
        self.uncontrolled = (self.uncontrolled | flag) & ~clear
        return [(int(k), bool(self.uncontrolled[k]), float(error[k]), float(part[k]) if short[k] else None,
                 int(self.found[k])) for k in np.flatnonzero(flag | clear)]


def flown_part(old: model.State, flown: model.State, state: model.State):
    """How much of the model's motion since ``old`` a vehicle flew (N,): the larger of its displacement's and
    its speed's share of the model's, 1 where the model stood still."""
    modelled = np.hypot(*np.moveaxis(flown.position_m - old.position_m, -1, 0))
    moved = np.hypot(*np.moveaxis(state.position_m - old.position_m, -1, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        part = np.maximum(moved / modelled, state.speed_m_s / flown.speed_m_s)
    return np.where((modelled > 0.0) & (flown.speed_m_s > 0.0), part, 1.0)


def speed_vector(state: model.State):
    """Velocity as x + iy (m/s)."""
    return state.speed_m_s * np.exp(1j * state.heading_rad)
