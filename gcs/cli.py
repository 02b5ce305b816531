"""``gcs-swarm``: fly the paper's guidance offline (simulate) or over MAVLink."""
import argparse
import json
import sys

from . import runlog, scenario, simulate
from .config import ConfigError
from .control import Scheme

EXIT_CONFIG = 2


def _simulate(args) -> int:
    s = scenario.load(args.config)
    scheme = Scheme(args.scheme)
    flight = simulate.fly(s, scheme, args.vehicles, args.seed)
    summary = runlog.write_run(args.out, flight, s, scheme, args.seed, figure=not args.no_figure)
    print(json.dumps(summary, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcs-swarm", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="fly a scenario offline and write a run directory")
    sim.add_argument("--config", required=True, help="scenario YAML (configs/scenario1.yaml …)")
    sim.add_argument("--scheme", choices=[s.value for s in Scheme], default=Scheme.FREE_LEADER.value)
    sim.add_argument("--vehicles", type=int, default=7)
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--out", required=True, help="run directory to write")
    sim.add_argument("--no-figure", action="store_true", help="skip trajectories.png")
    sim.set_defaults(run=_simulate)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ConfigError as exc:
        print(f"gcs-swarm: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
