"""gcs-swarm: the decentralized triangular-mesh guidance of Bassolillo et al. (Drones 2022) for UAV swarms,
flown offline or live over MAVLink.

  gcs-swarm demo                          the bundled simulator's swarm flown live (start here)
  gcs-swarm simulate | sweep | check      the paper offline: one flight, the study, a scenario file checked
  gcs-swarm replay LOG                    a flight log in, the run directory out
  gcs-swarm --connect URL --config FILE   the live form: fly a real or simulated swarm (its options below)
  gcs-swarm agent | watch                 one guidance agent per aircraft over a swarm bus; a listening ground station

Each subcommand's options: gcs-swarm SUBCOMMAND -h."""
import argparse
import json
import logging
import os
import sys

from pathlib import Path

from .live import agent, demo, flyargs, mission, swarmbus, watch
from .study import fields, replay, replay_at, runlog, simulate, sweep
from . import scenario
from .config import ConfigError
from .guidance.control import Scheme

EXIT_CONFIG = 2
AS_WRITTEN_HELP = "switch off the scenario's named departures from the paper (docs/results.md)"


def writable_dir(path) -> str | None:
    """Why a run directory cannot be made at path (a file in the way, no permission), or None; nothing is
    created (a bad scenario found while flying must leave nothing behind)."""
    p = Path(path).absolute()
    if p.exists() and not p.is_dir():
        return f"--out {path}: a file is in the way"
    existing = next(q for q in (p, *p.parents) if q.exists())
    if not existing.is_dir():
        return f"--out {path}: {existing} is not a directory"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"--out {path}: {existing} is not writable"
    return None


def _simulate(args) -> int:
    s = scenario.load(args.config)
    why = writable_dir(args.out)
    if why is not None:
        print(f"gcs-swarm simulate: error: {why}", file=sys.stderr)
        return EXIT_CONFIG
    s = scenario.as_written(s) if args.as_written else s
    scheme = Scheme(args.scheme)
    flight = simulate.fly(s, scheme, args.vehicles, args.seed)
    summary = runlog.write_run(args.out, flight, s, scheme, args.seed, figure=not args.no_figure,
                               replay_html=not args.no_figure)
    print(verdict_line(flight, summary, s, args.vehicles, args.out))
    return 0


def verdict_line(flight, summary: dict, s, vehicles: int, out) -> str:
    """simulate's last line: the outcome, the rules as the flight kept them, the sub-swarms, the files."""
    from .live import rules
    outcome = (f"arrived at t = {summary['t_arrival_s']:.1f} s" if summary["arrived"]
               else f"not arrived within {s.arrival.time_limit_s:g} s")
    verdict = rules.judge(flight, s, list(range(1, vehicles + 1)))
    rule = "RULES BROKEN: " + "; ".join(verdict.broken) if verdict.broken else f"rules kept ({verdict.figures})"
    parts = summary.get("subswarms_final")
    split = f"; {parts} sub-swarms at the end" if isinstance(parts, int) and parts > 1 else ""
    files = ", ".join(sorted(p.name for p in Path(out).iterdir() if p.is_file()))
    return f"gcs-swarm simulate: {outcome}; {rule}{split}; in {out}/: {files}"


def _replay(args) -> int:
    s = scenario.load(args.config)
    scheme = Scheme(args.scheme) if args.scheme else None
    try:
        r = replay.replay(args.log, s, scheme, args.sysids, predicted=not args.no_predict, stale_s=args.stale,
                          ghost_horizon_s=args.ghost_horizon, scale=args.time_scale,
                          allow_truncated=args.allow_truncated)
    except replay.LogError as exc:
        print(f"gcs-swarm replay: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    summary = replay.write(args.out, r, args.log, figure=not args.no_figure)
    print(json.dumps(summary, indent=2))
    if args.at is not None:
        print(replay_at.explain(r, args.at))
    print(replay.last_line(r))
    return 0


def _check(args) -> int:
    s = scenario.load(args.config)
    scenario.start_state(s, args.vehicles, args.seed)
    if s.topology is not None:
        scenario.topology_indices(s, args.vehicles)
    print(f"{args.config}: ok ({s.name}, {len(s.obstacles)} obstacles, {args.vehicles} vehicles placed)")
    return 0


def _listed(kind):
    """argparse type for a comma-separated list of ``kind`` (a bad item exits 2 naming the option)."""
    def parse(text: str):
        try:
            items = [kind(x) for x in text.split(",") if x]
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad item in {text!r}") from None
        if not items:
            raise argparse.ArgumentTypeError("must list at least one")
        return items
    return parse


def _swarm_size(text: str) -> int:
    """argparse type of a swarm size: the smallest triangular mesh or more."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < scenario.MIN_VEHICLES:
        raise argparse.ArgumentTypeError(f"must be >= {scenario.MIN_VEHICLES} (the smallest triangular mesh), "
                                         f"got {value}")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _sweep(args) -> int:
    if args.random_fields is not None:
        if args.configs or args.scenarios:
            raise ConfigError("--random-fields", "flies the fields of --config; --configs and --scenarios do not apply")
        base = scenario.load(args.config)
        options = fields.options(args, args.sizes)
        configs = fields.write(Path(args.out) / "fields",
                               fields.generate(base, args.random_fields, args.field_seed, options))
    else:
        configs = ([Path(c) for c in args.configs] if args.configs
                   else sorted(Path(args.configs_dir).glob("scenario*.yaml")))
    if args.scenarios:
        names = set(args.scenarios.split(","))
        configs = [c for c in configs if c.stem in names]
    summary = sweep.sweep(args.out, configs, args.schemes, args.sizes, range(args.seeds), jobs=args.jobs,
                          figures=args.figures, as_written=args.as_written)
    print(summary)
    return 0


def _fly(args) -> int:
    if not (args.rate > 0 and args.time_scale > 0):
        print("gcs-swarm: error: --rate and --time-scale must be > 0", file=sys.stderr)
        return EXIT_CONFIG
    try:
        options = flyargs.options(args, scenario.load(args.config))
    except (ValueError, OSError) as exc:               # a bad signing key file, --require-signed alone
        print(f"gcs-swarm: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    return mission.fly(options)


def _bus_missing(name: str) -> bool:
    """Whether the swarm bus cannot open here (said in one line)."""
    why = swarmbus.missing()
    if why is not None:
        print(f"gcs-swarm {name}: error: {why}", file=sys.stderr)
    return why is not None


def _agent(args) -> int:
    if _bus_missing("agent"):
        return EXIT_CONFIG
    try:
        o, swarm = agent.options(args, scenario.load(args.config))
    except (ValueError, OSError) as exc:
        print(f"gcs-swarm agent: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    return agent.fly(o, swarm)


def _watch(args) -> int:
    if _bus_missing("watch"):
        return EXIT_CONFIG
    try:
        o = watch.options(args, scenario.load(args.config))
    except ValueError as exc:
        print(f"gcs-swarm watch: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    return watch.Watch(o).run()


def _live_form_help() -> str:
    """The live form's options and exit codes, for gcs-swarm -h."""
    text = flyargs.build_parser().format_help()
    options = text[text.index("options:"):].split("\n", 2)[2]             # its heading and -h left out
    return "the live form, gcs-swarm --connect URL --config FILE [options]:\n" + options


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcs-swarm", description=__doc__, epilog=_live_form_help(),
                                     formatter_class=flyargs.HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")
    add_parser = sub.add_parser

    def add(name, **kw):
        return add_parser(name, description=kw.get("help"), formatter_class=flyargs.HelpFormatter, **kw)
    sub.add_parser = add
    sim = sub.add_parser("simulate", help="fly a scenario offline and write a run directory")
    sim.add_argument("--config", required=True, help="scenario YAML (configs/scenario1.yaml …)")
    sim.add_argument("--scheme", choices=[s.value for s in Scheme], default=Scheme.FREE_LEADER.value,
                     help=flyargs.SCHEME_HELP)
    sim.add_argument("--vehicles", type=_swarm_size, default=7,
                     help=f"swarm size, at least {scenario.MIN_VEHICLES} (default 7)")
    sim.add_argument("--seed", type=int, default=0, help="the start positions' seed")
    sim.add_argument("--out", required=True, help="run directory to write")
    sim.add_argument("--no-figure", action="store_true", help="skip trajectories.png and replay.html")
    sim.add_argument("--as-written", action="store_true", help=AS_WRITTEN_HELP)
    sim.set_defaults(run=_simulate)

    chk = sub.add_parser("check", help="validate a scenario file (exit 2 naming the bad key)")
    chk.add_argument("--config", required=True, help="scenario YAML to validate")
    chk.add_argument("--vehicles", type=_swarm_size, default=7,
                     help=f"swarm size to place, at least {scenario.MIN_VEHICLES} (default 7)")
    chk.add_argument("--seed", type=int, default=0, help="the start positions' seed")
    chk.set_defaults(run=_check)

    sw = sub.add_parser("sweep", help="the paper's study: scenarios x sizes x schemes x seeds (resumable)")
    sw.add_argument("--out", required=True, help="sweep directory (runs/, summary.csv)")
    sw.add_argument("--configs-dir", default="configs", help="where scenario*.yaml live")
    sw.add_argument("--configs", nargs="*", help="explicit scenario files instead of --configs-dir")
    sw.add_argument("--scenarios", default="", help="names to keep, e.g. scenario1,scenario3")
    sw.add_argument("--schemes", type=_listed(Scheme), default=list(Scheme),
                    help="comma-separated (default: all three)")
    sw.add_argument("--sizes", type=_listed(_swarm_size), default=list(sweep.SIZES),
                    help="swarm sizes, comma-separated (default: " + ",".join(map(str, sweep.SIZES)) + ")")
    sw.add_argument("--seeds", type=_positive, default=sweep.SEEDS, help="seeds 0..K-1")
    sw.add_argument("--jobs", type=_positive, default=None, help="processes (default: all cores)")
    sw.add_argument("--figures", action="store_true", help="also draw each run's trajectories.png")
    sw.add_argument("--as-written", action="store_true", help=AS_WRITTEN_HELP)
    fields.add_arguments(sw)
    sw.set_defaults(run=_sweep)

    rp = sub.add_parser("replay", help="a flight log (tlog) in, the run directory out; the guidance re-run from it")
    rp.add_argument("log", help="tlog: ours (flight.tlog), MAVProxy's, QGroundControl's")
    rp.add_argument("--config", required=True, help="the scenario the flight flew (its origin is the frame)")
    rp.add_argument("--out", required=True, help="run directory to write")
    rp.add_argument("--scheme", choices=[s.value for s in Scheme],
                    help="the scheme flown (default: the log's tick records say; without them free-leader)")
    rp.add_argument("--sysids", type=flyargs.sysid_list, help="the vehicles, e.g. 1,3,5-9 (default: every one "
                    "with positions in the log)")
    rp.add_argument("--at", type=float, metavar="T", help="print every vehicle's state, neighbours, threats and the "
                    "safety filter's verdict at the tick nearest formation time T s")
    rp.add_argument("--no-predict", action="store_true", help="the bridge flew with --no-predict (these four: a log "
                    "without tick records; with them, the log's)")
    rp.add_argument("--stale", type=float, default=1.5, metavar="S", help="the bridge's --stale (default 1.5)")
    rp.add_argument("--ghost-horizon", type=float, metavar="S", help="the bridge's --ghost-horizon")
    rp.add_argument("--time-scale", type=float, metavar="K",
                    help="vehicle s per wall s where the log has no TIMESYNC stamps of the bridge's clock "
                         "(default: measured from the vehicles' time_boot_ms)")
    rp.add_argument("--allow-truncated", action="store_true", help="replay a cut log's complete messages")
    rp.add_argument("--no-figure", action="store_true", help="skip trajectories.png and replay.html")
    rp.set_defaults(run=_replay)

    dm = sub.add_parser("demo", help="fly the bundled simulator's swarm over loopback MAVLink, live")
    demo.add_arguments(dm)
    dm.set_defaults(run=demo.run)

    ag = sub.add_parser("agent", help="the guidance of one aircraft beside its own autopilot, the swarm heard "
                        "over the swarm bus (docs/agents.md)")
    agent.add_arguments(ag)
    ag.set_defaults(run=_agent)

    wa = sub.add_parser("watch", help="a ground station that only listens to the swarm bus: live view, run directory")
    watch.add_arguments(wa)
    wa.set_defaults(run=_watch)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    live = bool(argv) and argv[0].startswith("-") and argv[0] not in ("-h", "--help")
    args = (flyargs.build_parser() if live else build_parser()).parse_args(argv)
    if live:
        args.run = _fly
    logging.basicConfig(level=logging.WARNING - 10 * getattr(args, "verbose", 0), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    try:
        return args.run(args)
    except ConfigError as exc:
        print(f"gcs-swarm: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
