"""Could a vehicle have flown from its last accepted fix to this one? The gate every position passes.

Pure: fixes in, the reason for a refusal (or None) out; no clock, no I/O, so the bridge and a per-aircraft
agent judge positions alike. Without signing anyone who reaches a link can send a well-formed position for
any sysid (docs/reliability.md); the gate refuses what no vehicle of the envelope can do:

- time: the vehicle's clock (time_boot_ms) must advance (a late, duplicated or replayed report does not),
  unless it went back by ``clock_jump_s`` or more: a restart (a rebooted autopilot).
- horizontal: |p − p₀| ≤ V_max·(1 + speed_margin)·Δt + noise_m, Δt the vehicle's time between the fixes
  (the time both positions were measured, whatever the link did with them), but never more than ours since
  the last accepted fix arrived plus ``clock_slack_s`` (after a restart: ours alone): a clock that runs ahead
  buys no reach. It is not refused for that alone: a vehicle whose previous fix was delayed (a stalled link
  or process) looks ahead of ours by the delay, and refusing it would lock it out for as long as the delay
  lasted (measured: 3.5 s on a loaded machine at 20×, every later fix refused). The margin covers wind on a
  plane and a controller's overshoot, the noise two fixes' GPS error.
- vertical: |h − h₀| ≤ climb_max_m_s·Δt + alt_noise_m (h above home).
- the reported ground speed within V_max·(1 + speed_margin) + speed_noise_m_s (the bridge predicts
  positions and places a silent vehicle's keep-out circles along it).

A fake that stays within these limits (a slow drift) passes: only signing or source pinning stops it.
"""
import math
from typing import NamedTuple

SPEED_MARGIN = 0.25            # above V_max: wind on a plane, speed overshoot
NOISE_M = 5.0                  # two GPS fixes' horizontal error
SPEED_NOISE_M_S = 1.0
CLIMB_MAX_M_S = 10.0           # twice the fastest default climb or sink of the three (ArduPlane TECS_CLMB_MAX,
#                                TECS_SINK_MAX: 5 m/s; ArduCopter WPNAV_SPEED_UP 2.5; PX4 MPC_Z_VEL_MAX_UP 3)
ALT_NOISE_M = 5.0
CLOCK_SLACK_S = 1.0            # how much longer than ours the vehicle's time between two fixes may count
CLOCK_JUMP_S = 10.0            # a clock going back this far is a restart (reboot), judged on our clock alone


class Fix(NamedTuple):
    """One position report: the vehicle's clock, ours when it arrived, ENU metres, altitude above home (m),
    the ground speed it reports."""

    time_boot_s: float
    heard_s: float
    east_m: float
    north_m: float
    alt_m: float
    speed_m_s: float = 0.0


class Limits(NamedTuple):
    """What the vehicle can do (speed_max_m_s: the envelope's V_max) and the margins the gate allows."""

    speed_max_m_s: float = math.inf
    climb_max_m_s: float = CLIMB_MAX_M_S
    speed_margin: float = SPEED_MARGIN
    noise_m: float = NOISE_M
    speed_noise_m_s: float = SPEED_NOISE_M_S
    alt_noise_m: float = ALT_NOISE_M
    clock_slack_s: float = CLOCK_SLACK_S
    clock_jump_s: float = CLOCK_JUMP_S


def refusal(last: Fix | None, new: Fix, limits: Limits) -> str | None:
    """Why ``new`` cannot follow the last accepted fix ``last`` (None: plausible; the first fix always is)."""
    speed_max = limits.speed_max_m_s * (1 + limits.speed_margin)
    if new.speed_m_s > speed_max + limits.speed_noise_m_s:
        return f"reported ground speed {new.speed_m_s:.1f} m/s beyond {speed_max:.1f} m/s"
    if last is None:
        return None
    dt_boot, dt_ours = new.time_boot_s - last.time_boot_s, max(new.heard_s - last.heard_s, 0.0) + limits.clock_slack_s
    if dt_boot <= -limits.clock_jump_s:                     # a restarted clock: our time alone
        dt = dt_ours
    elif dt_boot <= 0:
        return f"time_boot_ms does not advance ({dt_boot:+.2f} s)"
    else:
        dt = min(dt_boot, dt_ours)
    moved = math.hypot(new.east_m - last.east_m, new.north_m - last.north_m)
    reach = speed_max * dt + limits.noise_m
    if moved > reach:
        return f"{moved:.0f} m from the last accepted fix {dt:.2f} s before (reach {reach:.1f} m)"
    climbed = abs(new.alt_m - last.alt_m)
    reach = limits.climb_max_m_s * dt + limits.alt_noise_m
    if climbed > reach:
        return f"altitude {climbed:.0f} m from the last accepted fix {dt:.2f} s before (reach {reach:.1f} m)"
    return None
