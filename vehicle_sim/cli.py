"""``vehicle-sim``: N MAVLink vehicles of one autopilot flavour, from a scenario's seeded start."""
import argparse
import logging
import math
import sys

from gcs.config import ConfigError

from .faults import GLITCH_S, Faults, parse_event, parse_pilot, parse_window
from gcs.mavlink.signing import load_key

from .flavours import FLAVOURS
from .params import load_parm
from .radio import BUFFER_B
from .simulator import Options, Simulator


def _param(text):
    name, _, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not (name and math.isfinite(number)):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (a finite number), got {text!r}")
    return name, number


def _argument(parse):
    """An argparse type from a parser that raises ValueError: its message, one line, exit 2."""
    def convert(text):
        try:
            return parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return convert


_window, _pilot = _argument(parse_window), _argument(parse_pilot)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vehicle-sim", description=__doc__)
    p.add_argument("--config", required=True, help="scenario YAML (start area, origin, speeds, gains)")
    p.add_argument("--vehicles", type=int, default=1)
    p.add_argument("--seed", type=int, default=0, help="start positions (as gcs-swarm simulate) and faults")
    p.add_argument("--flavour", choices=sorted(FLAVOURS), default="arducopter")
    links = p.add_mutually_exclusive_group(required=True)
    links.add_argument("--connect", metavar="URL", help="all vehicles on one link: udpout:H:P, udpin:H:P, tcpin:H:P")
    links.add_argument("--listen", choices=("udp", "tcp"), help="one link per vehicle, like SITL instances")
    p.add_argument("--host", default="127.0.0.1", help="address to bind with --listen")
    p.add_argument("--base-port", type=int, default=5760, help="vehicle k listens on base + step·(k−1); 0 = free")
    p.add_argument("--port-step", type=int, default=10)
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--boot-s", type=float, metavar="S",
                   help="simulated seconds from power-on until arming is accepted, the firmware's boot (no GPS fix, "
                        "lat = lon = 0, an EKF not yet using GPS, arming refused with its texts) scaled to it "
                        "(default: the firmware's, as SITL boots: arducopter 41.5, arduplane 22.7, px4 12; "
                        "0: at once)"),
    p.add_argument("--wind", type=float, nargs=2, default=(0.0, 0.0), metavar=("EAST_M_S", "NORTH_M_S"))
    p.add_argument("--gps-noise", type=float, default=0.0, metavar="SIGMA_M")
    p.add_argument("--loss", type=float, default=0.0, help="packet loss probability, each direction")
    p.add_argument("--latency", type=float, default=0.0, metavar="S")
    p.add_argument("--jitter", type=float, default=0.0, metavar="S")
    p.add_argument("--silent", type=_window, action="append", default=[], metavar="SYSID@S[-E]",
                   help="vehicle falls silent (sends and hears nothing) at simulated time S, until E if given")
    p.add_argument("--deaf", type=_window, action="append", default=[], metavar="SYSID@S[-E]",
                   help="vehicle goes deaf at S (until E if given): it reports on but hears nothing, no command, "
                        "setpoint, mode change or parameter, as with its uplink lost")
    p.add_argument("--pilot", type=_pilot, action="append", default=[], metavar="SYSID@S[-E][:HEADING_DEG,SPEED_M_S]",
                   help="a pilot flies the vehicle from S (until E if given): the compass heading and speed given, "
                        "or the velocity it had at S, at the altitude it had, whatever it is told; it still hears "
                        "and answers, and its mode stays; at E it re-enters its mode and obeys again")
    p.add_argument("--freeze", type=_argument(parse_event), action="append", default=[], metavar="SYSID@S",
                   help="vehicle's telemetry values freeze at S (heartbeats go on)")
    p.add_argument("--gps-glitch", type=_window, action="append", default=[], metavar="SYSID@S[-E]",
                   help="the vehicle's reported position jumps --gps-glitch-m away at S and back at E "
                        f"(default S + {GLITCH_S:g} s)")
    p.add_argument("--gps-glitch-m", type=float, default=200.0, metavar="M")
    p.add_argument("--no-fix", type=int, action="append", default=[], metavar="SYSID",
                   help="the vehicle never gets a GPS fix: its boot stops short of it (no position, arming refused)")
    p.add_argument("--faults-from-arming", action="store_true",
                   help="--silent/--deaf/--pilot/--freeze/--gps-glitch times count from each vehicle's first arming, not from boot")
    p.add_argument("--params", metavar="FILE.parm",
                   help="boot values of parameters, ArduPilot .parm format (NAME VALUE lines, # comments)")
    p.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE",
                   help="boot value of a parameter (repeatable; over --params)")
    p.add_argument("--dynamics", choices=("firmware", "paper"), default="firmware",
                   help="firmware (default): each autopilot's inner loop from its parameters, as SITL answers "
                        "(docs/vehicle_sim.md); paper: Eq. 14-15 with the scenario's limits, the agile vehicle the "
                        "guidance was designed for")
    p.add_argument("--radio", type=float, metavar="BITRATE",
                   help="a SiK-like telemetry radio on every link: air rate in bit/s (SiK's per-packet overhead, "
                        "half duplex shared by all its vehicles both ways, tail-drop buffers, RADIO_STATUS to the "
                        "ground as SiK sends it)")
    p.add_argument("--radio-buffer", type=int, default=BUFFER_B, metavar="BYTES",
                   help=f"each side's transmit buffer (default {BUFFER_B}, SiK's on Si1000 radios)")
    p.add_argument("--radio-ecc", action="store_true", help="the radio's golay ECC on (each byte twice)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (32 bytes, 64 hex, or a passphrase): sign all telemetry, drop "
                        "unsigned/badly signed/replayed packets except RADIO_STATUS, as ArduPilot once keyed")
    p.add_argument("--log", metavar="CSV", help="ground truth in trajectory.csv columns")
    p.add_argument("--duration", type=float, default=float("inf"), metavar="S", help="exit after S simulated s")
    p.add_argument("--verbose", "-v", action="count", default=0)
    return p


def main(argv=None) -> int:
    a = parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING - 10 * a.verbose, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    try:
        glitch = {sysid: (start, start + GLITCH_S if end == float("inf") else end) for sysid, start, end in a.gps_glitch}
        faults = Faults(a.loss, a.latency, a.jitter, silent_s={sysid: (s, e) for sysid, s, e in a.silent},
                        deaf_s={sysid: (s, e) for sysid, s, e in a.deaf}, pilot=dict(a.pilot),
                        freeze_at_s=dict(a.freeze), glitch_s=glitch, glitch_m=a.gps_glitch_m,
                        from_arming=a.faults_from_arming, no_fix=frozenset(a.no_fix))
        key = load_key(a.signing_key) if a.signing_key else None
        params = {**(load_parm(a.params) if a.params else {}), **dict(a.param)}
        options = Options(a.config, a.vehicles, a.seed, a.flavour, a.connect, a.listen, a.host, a.base_port,
                          a.port_step, a.speedup, boot_s=a.boot_s, wind_m_s=tuple(a.wind),
                          gps_noise_m=a.gps_noise, faults=faults, log_path=a.log, params=params,
                          duration_s=a.duration, signing_key=key, dynamics=a.dynamics,
                          radio_bps=a.radio, radio_buffer_b=a.radio_buffer, radio_ecc=a.radio_ecc)
        sim = Simulator(options)
    except (ConfigError, ValueError, OSError) as e:
        print(f"vehicle-sim: {e}", file=sys.stderr)
        return 2
    return sim.run()
