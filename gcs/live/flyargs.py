"""Arguments of the live form ``gcs-swarm --connect URL … --config FILE`` (no subcommand)."""
import argparse

from ..guidance.control import Scheme
from .mission import ACTIONS, MIN_VEHICLES, Options

EXIT_CODES = """exit status of a live flight (the last line says which, with the worst figures):
  0    arrived, every rule kept
  1    stopped: too few vehicles could fly (--min-vehicles), a lost link, the time limit, an error
  2    bad arguments or scenario file (the message names the key)
  3    a rule broken, as the bridge's telemetry saw it in the formation phase: two vehicles closer than
       d_safety, one inside an obstacle or outside the fence (whether or not it arrived)
  130  interrupted (Ctrl-C, SIGTERM)"""


SCHEME_HELP = "the guidance scheme (paper Sec. 5)"


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written; every option's help ends with its default, unless it says it already or has
    none (a flag, an option that is off unless given)."""

    def _get_help_string(self, action):
        text, default = action.help or "", action.default
        if (not action.option_strings or "default" in text or default is None or default is False
                or default == [] or default == argparse.SUPPRESS or action.help == argparse.SUPPRESS):
            return text
        shown = ",".join(str(getattr(x, "value", x)) for x in default) if isinstance(default, (list, tuple)) \
            else getattr(default, "value", default)
        return f"{text} (default: {shown})"


def positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, not {text}")
    return value


def sysid_list(text: str) -> list[int]:
    """``"1,3,5-9"`` → [1, 3, 5, 6, 7, 8, 9]; every id within 1..250."""
    ids = []
    for part in filter(None, (x.strip() for x in text.split(","))):
        a, _, b = part.partition("-")
        try:
            lo, hi = int(a), int(b or a)
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad sysid list {text!r}") from None
        if not 1 <= lo <= hi <= 250:
            raise argparse.ArgumentTypeError(f"sysids must lie within 1..250, got {part!r}")
        ids.extend(range(lo, hi + 1))
    if not ids:
        raise argparse.ArgumentTypeError("empty sysid list")
    return sorted(set(ids))


LOG_HELP = "run directory: flight.tlog, trajectory.csv, metrics.json, scenario.yaml, trajectories.png, replay.html"


def add_flight_arguments(p: argparse.ArgumentParser, connect_required: bool = True, log_help: str = LOG_HELP) -> None:
    p.add_argument("--config", required=connect_required, help="scenario YAML (configs/scenario1.yaml …)")
    p.add_argument("--scheme", choices=[s.value for s in Scheme], default=Scheme.FREE_LEADER.value, help=SCHEME_HELP)
    who = p.add_mutually_exclusive_group()
    who.add_argument("--vehicles", type=int, help="expect sysids 1..N (default 7)")
    who.add_argument("--sysids", type=sysid_list, help="expect exactly these sysids, e.g. 1,3,5-9")
    p.add_argument("--rate", type=float, default=10.0, help="formation loop rate, Hz (default 10)")
    p.add_argument("--position-rate", type=positive, metavar="HZ",
                   help="GLOBAL_POSITION_INT asked of each vehicle at this rate (default: --rate); on a telemetry radio "
                        "half the formation rate halves the downlink (docs/bridge.md, the link budget)")
    p.add_argument("--log", metavar="DIR", help=log_help)
    p.add_argument("--on-arrival", choices=ACTIONS, default="hold", help="every vehicle's action once the swarm arrived")
    p.add_argument("--on-exit", choices=ACTIONS, default="hold", help="on Ctrl-C, a lost link or an error")
    p.add_argument("--source-system", type=int, default=254, help="the bridge's own sysid (a GCS is usually 255)")
    p.add_argument("--source-component", type=int, default=190, help="the bridge's own MAVLink component id")
    p.add_argument("--wait", type=float, default=120.0, metavar="S",
                   help="from the start, for every expected vehicle to be ready: its tcp: link listening, its "
                        "heartbeat, a usable position (GPS fix, EKF using it: an autopilot boots for 20-40 s); a "
                        "vehicle not ready by then is left out, naming what it lacks (default 120)")
    p.add_argument("--arm-timeout", type=float, default=120.0, metavar="S",
                   help="each vehicle's launch (mode, arm, take-off, as its state calls for) until it climbs; "
                        "then it is left out")
    p.add_argument("--min-vehicles", type=int, metavar="K",
                   help=f"the formation flies without the vehicles that cannot launch while at least K can; "
                        f"fewer: the mission stops (default {MIN_VEHICLES}, the smallest mesh; the number of "
                        f"vehicles: every one must launch)")
    p.add_argument("--stale", type=float, default=1.5, metavar="S",
                   help="telemetry older than this: no setpoints; a vehicle's source quiet this long: it may move to "
                        "another")
    p.add_argument("--setpoint-timeout", type=positive, metavar="S",
                   help="each vehicle's own timeout on guidance setpoints, set at preflight (ArduCopter GUID_TIMEOUT, "
                        "PX4 COM_OF_LOSS_T): how long it flies the last one before it brakes, whatever this bridge, "
                        "its machine or the link does. Default: two periods (0.2 s at --rate 10), the longest hold "
                        "the safety filter checks; a longer one lets a late tick fly a setpoint unchecked")
    p.add_argument("--ghost-horizon", type=float, metavar="S",
                   help="a silent vehicle may fly its last velocity this long (its keep-out circles cover the path; "
                        "default: --stale + the setpoint timeout + 2 s of braking)")
    p.add_argument("--no-predict", action="store_true",
                   help="guide from positions as received, not predicted by their age and the link delay (TIMESYNC)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (32 bytes, 64 hex, or a passphrase)")
    p.add_argument("--require-signed", action="store_true", help="with --signing-key: ignore unsigned telemetry")
    p.add_argument("--link-timeout", type=float, default=5.0, metavar="S", help="nothing heard this long: abort")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                   help="vehicle seconds per wall second: the simulator's --speedup (1 for real aircraft)")
    p.add_argument("--seed", type=int, default=0, help="recorded in metrics.json (the simulator's start seed)")
    p.add_argument("--stats", metavar="FILE", help="write formation-loop timing (tick duration, lateness, "
                   "telemetry-to-setpoint latency) as JSON")
    p.add_argument("--no-figure", action="store_true", help="skip trajectories.png")
    p.add_argument("--plain", action="store_true", help="plain log lines even on a terminal")
    p.add_argument("--verbose", "-v", action="count", default=0, help="more log lines (-vv: debug)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gcs-swarm", description="Fly a swarm over MAVLink with the paper's guidance "
        "(the other forms: gcs-swarm demo | simulate | sweep | replay | check | agent | watch; gcs-swarm -h lists "
        "them).", epilog=EXIT_CODES,
        formatter_class=HelpFormatter)
    p.add_argument("--connect", action="append", required=True, metavar="URL",
                   help="pymavlink connection (udpin:0.0.0.0:14550, udpout:H:P, tcp:H:5760, /dev/ttyUSB0,57600);"
                        " repeat for one link per vehicle")
    add_flight_arguments(p)
    return p


def options(args, scenario):
    """Mission options from parsed arguments."""
    from ..mavlink.signing import load_key
    if args.require_signed and not args.signing_key:
        raise ValueError("--require-signed needs --signing-key")
    key = load_key(args.signing_key) if args.signing_key else None
    sysids = args.sysids or list(range(1, (args.vehicles or 7) + 1))
    return Options(connect=tuple(args.connect), sysids=tuple(sysids), scenario=scenario, scheme=Scheme(args.scheme),
                   rate_hz=args.rate, position_rate_hz=args.position_rate, time_scale=args.time_scale, sysid=args.source_system,
                   compid=args.source_component, on_arrival=args.on_arrival, on_exit=args.on_exit, wait_s=args.wait,
                   arm_timeout_s=args.arm_timeout, min_vehicles=args.min_vehicles, stale_s=args.stale, setpoint_timeout_s=args.setpoint_timeout,
                   ghost_horizon_s=args.ghost_horizon,
                   predict=not args.no_predict, signing_key=key, require_signed=args.require_signed,
                   link_timeout_s=args.link_timeout, log_dir=args.log, stats_path=args.stats,
                   figure=not args.no_figure, seed=args.seed, tty=False if args.plain else None)
