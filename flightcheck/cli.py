"""The ``flightcheck`` command: exit 0 done and feasible, 1 done and infeasible, 2 bad input, 3 internal error."""

from __future__ import annotations

import argparse
import errno
import math
import os
import re
import sys
from pathlib import Path

from planner.errors import InputError
from planner.scenario import MAX_WIND, TURBULENCE

EXIT_FEASIBLE, EXIT_INFEASIBLE, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
#: Standard output was a pipe its reader closed (`| head`): 128 + SIGPIPE, as a shell reports it.
EXIT_BROKEN_PIPE = 141


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, with where to look, and exits 2 (through main)."""

    def error(self, message: str):
        command = self.prog.removeprefix("flightcheck").strip()
        where = f"{command}: " if command else ""
        raise InputError(f"{where}{message} (see '{self.prog} --help')")


def _number(name: str, cast=int, positive: bool = True, hi=None, lo=None, unit: str = ""):
    """An argparse type: ``cast`` (int or float), finite, > 0 (``positive``) or >= 0 (or >= ``lo``), <= ``hi``.

    ``name`` is not in the message: argparse prefixes it (``argument --seed: must be an integer
    >= 0, got '-1'``).
    """
    noun = "an integer" if cast is int else "a number"
    if lo is not None:
        low, low_ok = lo, (lambda v: v >= lo)
    elif positive:
        low, low_ok = ("1" if cast is int else "(0"), (lambda v: v > 0)
    else:
        low, low_ok = 0, (lambda v: v >= 0)
    if hi is not None:
        left = "" if str(low).startswith("(") else "["
        kind = f"{noun} in {left}{low}, {hi if cast is int else format(hi, 'g')}]"
    elif lo is None and positive:
        kind = "a positive integer" if cast is int else "a positive number"
    else:
        kind = f"{noun} >= {low:g}"
    if unit:
        kind += f" {unit}"

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            value = None
        if value is None or not math.isfinite(value) or not low_ok(value) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be {kind}, got {text!r}")
        return value

    parse.__name__ = name
    return parse


#: Upper bounds of the options whose size is memory or processes (a bigger value is a typo, not a study).
MAX_POP_SIZE = 100_000
MAX_RUNS = 100_000
MAX_DIM = 10_000
MAX_WORKERS = 1_024
#: A week, s: a cluster's queue can hold a job for days, and no wait is for ever.
MAX_WORKER_WAIT = 7 * 24 * 3600.0
MAX_WIND_SAMPLES = 10_000
#: Iterations and evaluations of one run: far beyond any study (the paper's are 200 and 6 000), and
#: a slip of digits would otherwise run for ever.
MAX_ITERATIONS = 10_000_000
MAX_NFEV = 10_000_000_000
#: Sampling step of a smoothed trajectory, s.
DT_RANGE = (0.001, 10.0)


def _fraction(name: str):
    """An argparse type: a number in (0, 1]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (0.0 < value <= 1.0):
            raise argparse.ArgumentTypeError(f"must be a number in (0, 1], got {text!r}")
        return value

    return parse


def _int_list(text: str) -> list[int]:
    try:
        values = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers such as 30,50, got {text!r}") from None
    if not values or min(values) <= 0 or max(values) > MAX_DIM:
        raise argparse.ArgumentTypeError(f"expected integers in [1, {MAX_DIM}] such as 30,50, got {text!r}")
    if len(set(values)) < len(values):
        raise argparse.ArgumentTypeError(f"expected each dimension once, got {text!r}")
    return values


def _path(text: str) -> Path:
    """An argparse type: a path, not empty (``Path("")`` is the current folder: an unset variable in a script)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a file or folder name, got {text!r}")
    return Path(text)


def _vector3(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(t) for t in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) and abs(v) <= MAX_WIND for v in values):
        raise argparse.ArgumentTypeError(f"expected three numbers E,N,U in m/s within +-{MAX_WIND:g} such as "
                                         f"3,0,0, got {text!r}")
    return values


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flightcheck", description="Plan, smooth, fly and verify UAV paths over terrain and threats.")
    p.add_argument("--debug", action="store_true", help="on an internal error, print the traceback")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("scenarios", help="list the built-in scenarios")

    pl = sub.add_parser("plan", help="plan a path with SCHHO or a baseline")
    pl.add_argument("scenario", help="built-in name (see `flightcheck scenarios`) or a scenario .toml file")
    pl.add_argument("--algorithm", default="default", help="default (SCHHO, then coarse-to-fine CMA-ES refinement and retries; see README), or one optimizer alone: schho (the paper's method), hho, pso, sca, woa, cmaes")
    pl.add_argument("--seed", type=_number("--seed", positive=False), default=1, help="random seed of the run (default 1)")
    pl.add_argument("--pop-size", type=_number("--pop-size", hi=MAX_POP_SIZE), default=30, help="population size N (default 30)")
    pl.add_argument("--iterations", type=_number("--iterations", hi=MAX_ITERATIONS), default=None,
                    help="iteration limit T (default 200, or unlimited when --max-nfev is given)")
    pl.add_argument("--max-nfev", type=_number("--max-nfev", hi=MAX_NFEV), default=None, help="exact evaluation budget")
    pl.add_argument("--encoding", default=None, help="cartesian, line or spherical (default: the scenario's)")
    pl.add_argument("--output", type=_path, default=None, help="write plan.json here")

    ck = sub.add_parser("check", help="the main job: plan, smooth, fly in JSBSim and verify the flown track")
    ck.add_argument("scenario", help="built-in name or a scenario .toml file")
    ck.add_argument("--algorithm", default="default", help="default (SCHHO, then coarse-to-fine CMA-ES refinement and retries; see README), or one optimizer alone: schho (the paper's method), hho, pso, sca, woa, cmaes")
    ck.add_argument("--seed", type=_number("--seed", positive=False), default=1, help="seed of the run: the planner uses it, the gusts a child of it (default 1)")
    ck.add_argument("--output-dir", type=_path, default=Path("flightcheck-out"),
                    help="where plan.json, trajectory.csv, flight.csv, verdict.json, report.html go")
    _weather_options(ck)

    vf = sub.add_parser("verify", help="judge a mission, plan, trajectory or flown log you bring, with no planning")
    vf.add_argument("scenario", help="built-in name or a scenario .toml file")
    vf.add_argument("subject", type=_path,
                    help="a mission (QGroundControl .plan, Mission Planner .waypoints, GeoJSON LineString), a plan.json, "
                         "a trajectory CSV (t,x,y,z,vx,vy,vz) or JSON (as smooth --output FILE.json writes it), a "
                         "flight.csv, a PX4 .ulg log, or a CSV of t and x,y,z or lat,lon,alt as flown; a .plan or "
                         "GeoJSON saved as .json, and a Mission Planner file whose first line is QGC WPL, are read "
                         "by their content")
    vf.add_argument("--output-dir", type=_path, default=Path("flightcheck-out"),
                    help="where verdict.json, report.html and the trajectory and flight go")
    vf.add_argument("--no-fly", action="store_true",
                    help="judge a path or trajectory as given: do not smooth or fly it")
    # only the flight uses it (its gusts and wind draws): given where nothing is flown, it is refused
    vf.add_argument("--seed", dest="flight_seed", type=_number("--seed", positive=False), default=None,
                    help="seed of the run: the gusts use a child of it (default 1)")
    _weather_options(vf)

    ex = sub.add_parser("export", help="write a plan.json's path as a ground-station mission, GeoJSON or KML")
    ex.add_argument("scenario", help="a scenario with a geo frame (a georeferenced DEM, [geo].crs or [geo].origin)")
    ex.add_argument("plan", type=_path, help="plan.json (from `flightcheck plan` or `check`)")
    ex.add_argument("--format", choices=EXPORT_FORMATS, required=True,
                    help="qgc: QGroundControl .plan with the scenario's zones as geofence; waypoints: Mission "
                         "Planner; geojson: a LineString of [lon, lat, alt], alt as --altitude says (AMSL by "
                         "default: the DEM's datum, not RFC 7946's ellipsoid), recorded in the property "
                         "altitude_ref; kml: Google Earth")
    ex.add_argument("--altitude", choices=("amsl", "relative", "terrain"), default="amsl",
                    help="how altitudes are written: amsl (MAV_FRAME_GLOBAL), relative to home "
                         "(GLOBAL_RELATIVE_ALT), or above the scenario's DEM (qgc: QGroundControl's 'calculated "
                         "above terrain', AMSL values worked out from the DEM; waypoints: GLOBAL_TERRAIN_ALT, the "
                         "vehicle follows its own terrain data); default amsl")
    ex.add_argument("--end", choices=("waypoint", "land", "rtl"), default="waypoint",
                    help="how a qgc or waypoints mission ends: hold at the last waypoint, land there, or return "
                         "to launch; default waypoint")
    ex.add_argument("--output", type=_path, required=True, help="the file to write")

    sm = sub.add_parser("smooth", help="smooth a plan into a flyable trajectory (CasADi + IPOPT)")
    sm.add_argument("scenario", help="built-in name or a scenario .toml file")
    sm.add_argument("plan", type=_path, help="plan.json (from `flightcheck plan`) whose waypoints start and end on the "
                                            "scenario's start and goal")
    sm.add_argument("--output", type=_path, default=None,
                    help="write the trajectory here: CSV t,x,y,z,vx,vy,vz,ax,ay,az (or JSON if the name ends in .json)")
    sm.add_argument("--dt", type=_number("--dt", float, lo=DT_RANGE[0], hi=DT_RANGE[1], unit="s"), default=0.1, help="sampling step, s (default 0.1)")
    sm.add_argument("--max-repairs", type=_number("--max-repairs", positive=False), default=3,
                    help="re-solves allowed when the sampled trajectory violates a constraint (default 3)")

    fl = sub.add_parser("fly", help="fly a trajectory CSV in JSBSim and verify the flown track")
    fl.add_argument("scenario", help="built-in name or a scenario .toml file")
    fl.add_argument("trajectory", type=_path,
                    help="trajectory CSV (at least t,x,y,z; velocity and acceleration derived if absent), or the "
                         ".json smooth --output writes")
    fl.add_argument("--output", type=_path, default=None, help="write the flight log (CSV) here")
    fl.add_argument("--wind", type=_vector3, default=None, help=WIND_HELP + " (default: the scenario's)")
    fl.add_argument("--turbulence", choices=TURBULENCE, default=None)
    fl.add_argument("--seed", type=_number("--seed", positive=False), default=1,
                    help="the gusts of check/verify --seed N (default 1): flies check's trajectory.csv as check flew it")

    fn = sub.add_parser("functions", help="the benchmark-function study (Table 3)")
    fn.add_argument("--dims", type=_int_list, default=[30, 50], help="dimensions, comma-separated (default 30,50)")
    fn.add_argument("--runs", type=_number("--runs", hi=MAX_RUNS), default=30, help="runs per cell (default 30)")
    fn.add_argument("--shifted", action="store_true", help="move each optimum off the origin (centre-bias check)")
    fn.add_argument("--algorithms", default=None, help="comma-separated subset (default all)")
    fn.add_argument("--iterations", type=_number("--iterations", hi=MAX_ITERATIONS), default=200)
    fn.add_argument("--pop-size", type=_number("--pop-size", hi=MAX_POP_SIZE), default=30)
    fn.add_argument("--seed", type=_number("--seed", positive=False), default=0)
    fn.add_argument("--output-dir", type=_path, default=Path("functions-out"))
    fn.add_argument("--preset", choices=("paper",), default=None,
                    help="paper: plain and shifted, n = 30 and 50, 30 runs, N = 30, T = 200, on the batch engine")
    _executor_options(fn)

    bt = sub.add_parser("batch", help="scenarios x algorithms x seeds: results.jsonl, summary, report; "
                                      "--preset paper for the paper's experiment")
    bt.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                    help="built-in names or .toml files (default with --preset paper: the four paper cases)")
    bt.add_argument("--preset", choices=("paper",), default=None,
                    help="paper: the four paper cases, the paper's five algorithms and CMA-ES, 30 runs, N = 30, T = 200, both protocols")
    bt.add_argument("--algorithms", default=None,
                    help="comma-separated optimizers (default every one), or 'default': the planner check uses")
    bt.add_argument("--runs", type=_number("--runs", hi=MAX_RUNS), default=None, help="runs per scenario and algorithm (30)")
    bt.add_argument("--stage", choices=("plan", "smooth", "fly"), default=None,
                    help="how far each run goes: plan (default), smooth (CasADi) or fly (and JSBSim)")
    bt.add_argument("--protocol", choices=("paper", "budget", "both"), default=None,
                    help="paper: same N and T for all (default); budget: same max_nfev for all; both "
                         "(default with --preset paper)")
    bt.add_argument("--pop-size", type=_number("--pop-size", hi=MAX_POP_SIZE), default=None, help="population size N (30)")
    bt.add_argument("--iterations", type=_number("--iterations", hi=MAX_ITERATIONS), default=None,
                    help="iterations T of the paper protocol (200)")
    bt.add_argument("--max-nfev", type=_number("--max-nfev", hi=MAX_NFEV), default=None,
                    help="evaluations of the equal-budget protocol (default 14000: SCHHO's use at N = 30, T = 200)")
    bt.add_argument("--seed", type=_number("--seed", positive=False), default=None, help="base seed (default 1)")
    bt.add_argument("--wind-samples", type=_number("--wind-samples", hi=MAX_WIND_SAMPLES), default=None,
                    help="flights per smoothed run with --stage fly, each under its own seeded draw of the steady "
                         "wind (turned up to 30 deg, scaled 0.75-1.25, as check --wind-samples) and gusts (default 1)")
    bt.add_argument("--wind", type=_vector3, default=None,
                    help=WIND_HELP + ", which the draws vary around (default: each scenario's)")
    bt.add_argument("--turbulence", choices=TURBULENCE, default=None,
                    help="gusts of the flights (default: the scenario's)")
    bt.add_argument("--trace-memory", action="store_true",
                    help="measure each run's memory with tracemalloc in a second, traced repetition (runs the planner "
                         "twice) instead of the worker's peak resident memory")
    bt.add_argument("--output-dir", type=_path, default=Path("batch-out"),
                    help="where results.jsonl, summary.csv/json, report.html/md and figures/ go")
    _executor_options(bt)
    p.commands = dict(sub.choices)
    for command in p.commands.values():  # `flightcheck plan x --debug` as well as `flightcheck --debug plan x`
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                             help="on an internal error, print the traceback")
    return p


#: What ``--wind`` means: weather reports give where the wind comes from, flightcheck where it goes.
WIND_HELP = "steady wind E,N,U in m/s, the velocity of the air (towards: wind from the east at 8 m/s is -8,0,0)"


def _weather_options(parser) -> None:
    """The options of ``check`` and ``verify`` for what the flight meets: wind, gusts and the wind study."""
    parser.add_argument("--wind", type=_vector3, default=None, help=WIND_HELP + " (default: the scenario's)")
    parser.add_argument("--turbulence", choices=TURBULENCE, default=None)
    parser.add_argument("--wind-samples", type=_number("--wind-samples", hi=MAX_WIND_SAMPLES), default=1, metavar="K",
                        help="fly the trajectory under K seeded wind and gust draws around --wind (default 1)")
    parser.add_argument("--require", type=_fraction("--require"), default=1.0, metavar="P",
                        help="with --wind-samples: feasible when the 95 %% Wilson lower bound of the pass rate is "
                             "at least P (default 1: every draw must pass)")
    parser.add_argument("--workers", type=_number("--workers", hi=MAX_WORKERS), default=None,
                        help="local processes for the wind draws (default one per core from 8 draws on)")


def _load_scenario(source, *, endpoints: bool = True):
    """The scenario ``source`` names, refused now if its ``[flight].aircraft`` has no shipped envelope.

    Every command refuses the same files: a plan or a batch flies nothing, but a plan.json of an
    unknown aircraft would be refused only at ``smooth``.
    """
    from flightcheck.limits import FlightLimits
    from planner.scenario import Scenario

    scenario = Scenario.load(source, endpoints=endpoints)
    FlightLimits.of(scenario)
    return scenario


#: Room an endpoint leaves to the clearance floor and the ceiling, m, below which a flight is warned of:
#: the vehicle hovers there, and the hover holds its height to some centimetres, not exactly.
ENDPOINT_ROOM = 1.0


def _note_endpoints_at_limits(scenario) -> None:
    """A note for a start or goal less than :data:`ENDPOINT_ROOM` inside the clearance floor or the ceiling."""
    lim = scenario.limits
    for name, p in (("start", scenario.start), ("goal", scenario.goal)):
        if p is None:
            continue
        above_floor = p[2] - float(scenario.terrain.height_at(p[0], p[1])) - lim.min_clearance
        if above_floor < ENDPOINT_ROOM:
            print(f"{scenario.name}: note: the {name} is {above_floor:.2f} m above the {lim.min_clearance:g} m "
                  f"clearance floor: the flight hovers there, and a sag of a millimetre fails the verdict; put it "
                  f"a few metres higher", file=sys.stderr)
        if lim.ceiling - p[2] < ENDPOINT_ROOM:
            print(f"{scenario.name}: note: the {name} is {lim.ceiling - p[2]:.2f} m below the {lim.ceiling:g} m "
                  f"ceiling: the flight hovers there, and a rise of a millimetre fails the verdict; put it a few "
                  f"metres lower", file=sys.stderr)


def _note_off_map(scenario) -> None:
    for item in scenario.off_map():
        print(f"{scenario.name}: note: {item} lies wholly outside the map, so nothing here can meet it "
              f"(latitude and longitude swapped, or another site's file?)", file=sys.stderr)


def _weather_given(args) -> list[str]:
    """The weather options given on the command line (by value: a default is not "given")."""
    given = [name for name, value in (("--wind", args.wind), ("--turbulence", args.turbulence),
                                      ("--workers", args.workers), ("--seed", getattr(args, "flight_seed", None)))
             if value is not None]
    if args.wind_samples != 1:
        given.append("--wind-samples")
    if args.require != 1.0:
        given.append("--require")
    return given


def _check_weather(args, flies: str | None) -> None:
    """An :class:`InputError` for weather options that would be ignored: ``flies`` says why nothing is flown."""
    given = _weather_given(args)
    if flies is not None and given:
        raise InputError(f"{flies}: {', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to a flight "
                         f"flightcheck flies")
    for option in ("--require", "--workers"):
        if option in given and args.wind_samples == 1:
            raise InputError(f"{option} is for a wind study: it needs --wind-samples K with K > 1")
    if args.require < 1.0:
        from flightcheck.stats import wilson_interval

        K = args.wind_samples
        best = wilson_interval(K, K)[0]
        if best < args.require:
            # K of K gives the lower bound K / (K + z^2): the fewest draws that can reach P
            needed = math.ceil(args.require * 1.96**2 / (1.0 - args.require))
            while wilson_interval(needed, needed)[0] < args.require:
                needed += 1
            raise InputError(f"--require {args.require:g} cannot be met with --wind-samples {K}: even {K} of {K} "
                             f"feasible gives a 95 % lower bound of {math.floor(best * 1000) / 1000:.3f}; it needs "
                             f"at least {needed} draws")


def _executor_options(parser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_number("--workers", hi=MAX_WORKERS), default=None,
                       help="local processes (default one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT)")
    parser.add_argument("--worker-wait", type=_number("--worker-wait", cast=float, hi=MAX_WORKER_WAIT, unit="s"),
                        default=None, metavar="SECONDS",
                        help="with --scheduler: how long the cluster may have no worker (at the start, as an "
                             "adaptive one starts them for the queued runs, or later) before the batch ends "
                             "(default 60)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the batch in --output-dir: keep the recorded runs, run the missing ones")


#: Options whose value is a vector that may start with a minus sign (``--wind -8,0,0``).
_VECTOR_OPTIONS = ("--wind",)
_NEGATIVE_VECTOR = re.compile(r"-[0-9.]")


def _join_negative_vectors(argv: list[str]) -> list[str]:
    """``--wind -8,0,0`` as ``--wind=-8,0,0``: argparse reads a value starting with ``-`` as an option.

    A wind from the east is a negative east component, so the form the help text and the README
    give must work as written.
    """
    out = []
    i = 0
    while i < len(argv):
        if argv[i] in _VECTOR_OPTIONS and i + 1 < len(argv) and _NEGATIVE_VECTOR.match(argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    # the command line draws figures into files only: a desktop's MPLBACKEND (or a mistyped one) is not for it
    backend = os.environ.get("MPLBACKEND")
    os.environ["MPLBACKEND"] = "agg"
    # a file name that is not UTF-8 (Linux names are bytes) is printed escaped, as Python's stderr does
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    try:
        return _main(argv)
    finally:
        if backend is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = backend


def _main(argv: list[str] | None) -> int:
    argv = _join_negative_vectors(sys.argv[1:] if argv is None else list(argv))
    debug = "--debug" in argv
    # a study's runs are recorded as they end: an interrupted one goes on from them
    interrupted = "flightcheck: interrupted" + (" (the runs done so far are kept: --resume goes on from them)"
                                                if argv and argv[0] in ("batch", "functions") else "")
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if extra:  # name the command whose options these are not
            parser.commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
        debug = bool(getattr(args, "debug", debug))
        _check_outputs(args)
        with _messages_off_the_data(args):
            return _COMMANDS[args.command](args)
    except InputError as exc:
        if debug and exc.__cause__ is not None:  # what the environment raised (a lost worker's pool), for a report
            import traceback

            traceback.print_exception(exc.__cause__)
        print(f"flightcheck: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(interrupted, file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of standard output left (`| head`): nothing more can reach it, and Python would
        # complain again on exit while flushing; 141 is what a shell reports for a command SIGPIPE ends
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return EXIT_BROKEN_PIPE
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else EXIT_INTERNAL
    except Exception as exc:  # a bug, not a verdict: never exit 1 for it
        if isinstance(exc, OSError) and exc.errno in _PATH_ERRNOS:  # a path given that names no file at all
            name = str(exc.filename) if exc.filename is not None else "a path given"
            shown = name if len(name) <= 80 else name[:77] + "..."
            print(f"flightcheck: error: {_one_line(shown)}: {exc.strerror}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if _interrupted(exc):
            print(interrupted, file=sys.stderr)
            return 130
        if debug:
            import traceback

            traceback.print_exc()
        hint = "the traceback is above" if debug else "run with --debug for the traceback"
        print(f"flightcheck: internal error: {type(exc).__name__}: {_one_line(str(exc))} ({hint})", file=sys.stderr)
        return EXIT_INTERNAL


#: Errors of a path as written (too long a name, a loop of links) rather than of the files behind it.
_PATH_ERRNOS = (errno.ENAMETOOLONG, errno.ELOOP)


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` stands for a Ctrl-C: an extension (JSBSim's loader) turns one inside it into a SystemError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _one_line(text: str) -> str:
    """``text`` with line breaks and other unprintable characters escaped (a file name or a key may hold them)."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


# --------------------------------------------------------------------------- outputs

#: The output options of each command (attribute, option, file or folder), checked before any work.
_OUTPUTS = {
    "plan": ("output", "--output", "file"),
    "smooth": ("output", "--output", "file"),
    "fly": ("output", "--output", "file"),
    "check": ("output_dir", "--output-dir", "folder"),
    "verify": ("output_dir", "--output-dir", "folder"),
    "export": ("output", "--output", "file"),
    "batch": ("output_dir", "--output-dir", "folder"),
    "functions": ("output_dir", "--output-dir", "folder"),
}


#: The input file of each command that reads one, which its output must not replace.
_INPUTS = {"smooth": "plan", "fly": "trajectory", "export": "plan", "verify": "subject"}
#: The files a batch or a function study writes in its folder (besides figures/).
_BATCH_FILES = ("batch.json", "results.jsonl", "summary.csv", "summary.json", "report.md", "report.html")


def _messages_off_the_data(args):
    """Everything the command prints on standard error when its output file is standard output.

    ``--output /dev/stdout`` then gives the file alone, for a pipe (``| jq``) or a redirection
    that a ground station or flightcheck itself reads back.
    """
    import contextlib

    from planner.files import stream_fd

    attr = _OUTPUTS.get(args.command, (None,))[0]
    path = getattr(args, attr, None) if attr else None
    if path is not None and stream_fd(Path(path)) == 1:
        return contextlib.redirect_stdout(sys.stderr)
    return contextlib.nullcontext()


def _check_outputs(args) -> None:
    """InputError unless the command's output file or folder can be written: before any work is done.

    Also refused before any work: an output that would replace the command's own input, and a
    folder standing where an output file goes.
    """
    attr, option, kind = _OUTPUTS.get(args.command, (None, None, None))
    path = getattr(args, attr, None) if attr else None
    if path is None:
        return
    path = Path(path)
    if kind == "file":
        if path.is_dir():
            raise InputError(f"{path}: {option} is a folder; expected a file name")
        if not path.name:
            raise InputError(f"{path}: {option} has no file name; expected a file such as plan.json")
        from planner.files import written_in_place

        if not written_in_place(path):  # a stream (/dev/stdout) or a pipe needs no writable folder
            _check_folder(path.parent, option, path)
        targets = [path]
    else:
        _check_folder(path, option, path)
        from flightcheck.pipeline import OUTPUT_FILES

        targets = [path / name for name in (OUTPUT_FILES if args.command in ("check", "verify") else _BATCH_FILES)]
        if args.command in ("batch", "functions"):
            from flightcheck.reporting.batch import FIGURES_DIR  # matplotlib, which the batch's report imports anyway

            figures = path / FIGURES_DIR
            if (figures.exists() or figures.is_symlink()) and not figures.is_dir():
                raise InputError(f"{figures}: is not a folder, where {args.command} writes its figures; remove it or "
                                 f"choose another {option}")
            if figures.is_dir():
                targets += sorted(figures.glob("*.png"))
        for target in targets:
            if target.is_dir():
                raise InputError(f"{target}: is a folder where {args.command} writes a file; remove it or choose "
                                 f"another {option}")
    source = getattr(args, _INPUTS.get(args.command, ""), None)
    if source is not None and Path(source).exists():
        same = [t for t in targets if t.exists() and os.path.samefile(t, source)]
        if same:
            raise InputError(f"{source}: {args.command} would write over its own input ({option} {path}); copy it "
                             f"elsewhere or choose another {option}")


def _check_folder(folder: Path, option: str, shown: Path) -> None:
    """Create ``folder`` (and its missing parents) and a file in it, then remove what was created."""
    import os
    import tempfile

    missing = []
    existing = folder
    while not (existing.exists() or existing.is_symlink()) and existing.parent != existing:
        missing.append(existing)
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise InputError(f"{shown}: {option}: {existing} is not a folder; expected a writable folder")
    created = []
    try:
        for d in reversed(missing):
            try:
                d.mkdir()
            except OSError as exc:
                raise InputError(f"{shown}: {option}: cannot create the folder {d} ({exc.strerror or exc}); "
                                 f"expected a writable folder") from None
            created.append(d)
        try:
            fd, probe = tempfile.mkstemp(prefix=".flightcheck-probe.", dir=folder)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise InputError(f"{shown}: {option}: cannot write in {folder} ({exc.strerror or exc}); expected a "
                             f"writable folder") from None
    finally:
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass


def _reason(violation) -> str:
    """``constraint: message`` on one line, for stderr."""
    return f"{violation.constraint}: {violation.message}"


def _exit_status(feasible: bool, violations) -> int:
    """0 when feasible; else 1, with the first violation on stderr."""
    if feasible:
        return EXIT_FEASIBLE
    reason = _reason(violations[0]) if violations else "no reason recorded"
    print(f"flightcheck: infeasible: {reason}", file=sys.stderr)
    return EXIT_INFEASIBLE


def _cmd_scenarios(args) -> int:
    from planner.scenario import builtin_descriptions

    items = builtin_descriptions()
    width = max(map(len, items))
    for name, text in items.items():
        print(f"{name:<{width}}  {text}")
    return EXIT_FEASIBLE


def check_algorithm(name: str) -> None:
    from planner.planning import check_algorithm as check

    try:
        check(name)
    except InputError as exc:
        raise InputError(f"--algorithm: {exc}") from None


def _warm_up(scenario, algorithm: str) -> None:
    """Load (or, once per install, compile) the kernels before planning: progress shows, plan time excludes it."""
    import planner
    from planner import optimizers

    say = lambda text: print(f"{scenario.name}: {text}", file=sys.stderr, flush=True)  # noqa: E731
    # one call for the default pipeline: one progress line, and SCHHO's and CMA-ES's kernels can
    # compile in a second process beside the cost kernel when a core is free
    planner.warm_up(algorithm if algorithm in optimizers.names() else "default", progress=say)
    if getattr(scenario, "zones", ()):
        from planner._jit_cache import compiled
        from planner.constraints import zone_kernel

        compiled(zone_kernel)  # loaded (or compiled once per install) before the plan's clock


def _cmd_plan(args) -> int:
    from flightcheck.plan_file import write_plan
    from planner.encoding import ENCODINGS
    from planner.planning import plan

    scenario = _load_scenario(args.scenario)
    check_algorithm(args.algorithm)
    if args.encoding is not None and args.encoding not in ENCODINGS:
        raise InputError(f"--encoding: unknown encoding '{args.encoding}'; expected one of {', '.join(ENCODINGS)}")
    _warm_up(scenario, args.algorithm)
    res = plan(scenario, algorithm=args.algorithm, seed=args.seed, pop_size=args.pop_size,
               iterations=args.iterations, max_nfev=args.max_nfev, encoding=args.encoding)
    verdict = "feasible" if res.feasible else "INFEASIBLE"
    print(
        f"{scenario.name}: {res.algorithm} seed {res.seed} ({res.encoding} encoding): {verdict}, cost {res.cost:.4f}, "
        f"length {res.length:.1f} m, min clearance {res.report.min_clearance:.1f} m, "
        f"{res.nfev} evaluations in {res.nit} iterations, {res.time:.2f} s", flush=True  # before data to stdout
    )
    if args.output is not None:
        write_plan(args.output, scenario, res)
        _say_wrote(args.output)
    return _exit_status(res.feasible, res.violations)


def _cmd_check(args) -> int:
    from flightcheck.pipeline import check_scenario, write_outputs

    _check_weather(args, None)
    scenario = _load_scenario(args.scenario)
    _note_off_map(scenario)
    _note_endpoints_at_limits(scenario)
    check_algorithm(args.algorithm)
    _warm_up(scenario, args.algorithm)
    result = check_scenario(scenario, algorithm=args.algorithm, seed=args.seed, wind=args.wind, turbulence=args.turbulence,
                            wind_samples=args.wind_samples, require=args.require, workers=args.workers,
                            progress=lambda text: print(f"{scenario.name}: {text}", file=sys.stderr, flush=True))
    files = write_outputs(scenario, result, args.output_dir)
    _print_check_summary(scenario, result)
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return _exit_status(result.feasible, result.verdict.violations)


def _cmd_verify(args) -> int:
    from flightcheck.pipeline import verify_subject, write_outputs
    from flightcheck.subject import load_subject

    _check_weather(args, "--no-fly judges the subject as given" if args.no_fly else None)
    scenario = _load_scenario(args.scenario, endpoints=False)
    _note_off_map(scenario)
    subject = load_subject(args.subject, scenario)
    if subject.kind in ("flight", "track"):
        _check_weather(args, f"{subject.source} was flown already")
    seed = 1 if args.flight_seed is None else args.flight_seed
    result = verify_subject(scenario, subject, fly=not args.no_fly, seed=seed, wind=args.wind,
                            turbulence=args.turbulence, wind_samples=args.wind_samples, require=args.require,
                            workers=args.workers,
                            progress=lambda text: print(f"{scenario.name}: {text}", file=sys.stderr, flush=True))
    files = write_outputs(scenario, result, args.output_dir)
    _print_check_summary(scenario, result)
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return _exit_status(result.feasible, result.verdict.violations)


#: ``flightcheck export --format`` choices.
EXPORT_FORMATS = ("qgc", "waypoints", "geojson", "kml")


def _cmd_export(args) -> int:
    import numpy as np

    from flightcheck import missions
    from flightcheck.pipeline import note_fence_left_out, verify_subject
    from flightcheck.plan_file import read_plan
    from flightcheck.subject import Subject, mission_subject

    scenario = _load_scenario(args.scenario, endpoints=False)
    if scenario.frame is None:
        raise InputError(f"{scenario.source}: export needs a geo frame (a georeferenced DEM, [geo].crs or "
                         f"[geo].origin) to turn x/y into latitude and longitude")
    if args.format == "kml" and args.altitude != "amsl":
        raise InputError(f"export: --format kml writes absolute altitudes (altitudeMode absolute); --altitude "
                         f"{args.altitude} is for qgc, waypoints and geojson")
    if args.format in ("geojson", "kml") and args.end != "waypoint":
        raise InputError(f"export: --format {args.format} writes a path, not a mission; --end {args.end} is for qgc "
                         f"and waypoints")
    waypoints = read_plan(args.plan)
    off = ~scenario.terrain.contains(waypoints[:, 0], waypoints[:, 1])
    if off.any():
        i = int(np.argmax(off))
        x0, x1, y0, y1 = scenario.terrain.extent
        raise InputError(f"{args.plan}: waypoints[{i}] ({waypoints[i, 0]:.1f}, {waypoints[i, 1]:.1f}) is outside "
                         f"{scenario.name}'s map (x {x0:.1f} to {x1:.1f}, y {y0:.1f} to {y1:.1f} m): a plan of another "
                         f"scenario?")
    # what each format's writer takes of the command line: --format kml and geojson refused the rest above
    mission = {"altitude": args.altitude, "end": args.end}
    given = {"qgc": mission, "waypoints": mission, "geojson": {"altitude": args.altitude}, "kml": {}}[args.format]
    options, left_out = missions.mission_options(scenario, waypoints, args.format, **given)
    # written where flightcheck reads it back first: a file it would itself refuse (a point on the
    # map's edge that the format's rounding puts off it) reaches neither the output nor a ground station
    import dataclasses
    import tempfile

    from planner.files import atomic_write_bytes

    with tempfile.TemporaryDirectory(prefix="flightcheck-export-") as folder:
        draft = missions.write_path(Path(folder) / "mission", waypoints, scenario.frame, scenario.terrain,
                                    fmt=args.format, **options)
        if args.format in ("qgc", "waypoints", "geojson"):
            # a mission is judged as read back, as `verify --no-fly` reads it: an RTL adds the way home;
            # by the format written, not the file's name: Mission Planner users save .txt
            suffix = {"qgc": ".plan", "waypoints": ".waypoints"}.get(args.format, ".geojson")
            try:
                subject = mission_subject(draft, suffix, scenario)
            except InputError as exc:
                raise InputError(f"{args.plan}: its waypoints do not make a {args.format} mission that reads back, "
                                 f"so nothing was written: {str(exc).replace(str(draft), args.output.name)}") from None
            subject = dataclasses.replace(subject, source=str(args.output))
        else:  # KML is written for people to look at; nothing reads it back
            subject = Subject("path", str(args.plan), f"plan.json, {len(waypoints)} waypoints", waypoints)
        note_fence_left_out(left_out, args.output.name)
        verdict = verify_subject(scenario, subject, fly=False).verdict
        # the summary before the data, as every command prints it: --output /dev/stdout stays a clean file after it
        print(f"{scenario.name}: {subject.description}: {'feasible' if verdict.feasible else 'INFEASIBLE'}"
              + ("" if verdict.feasible else f" ({verdict.first_reason()})"), flush=True)
        # written either way (the ground station may want to see it), but the exit status tells
        written = atomic_write_bytes(args.output, draft.read_bytes())
    _say_wrote(written, f" ({args.format}, {len(waypoints)} points, altitudes {args.altitude})")
    return _exit_status(verdict.feasible, verdict.violations)


def _say_wrote(path, note: str = "") -> None:
    """``wrote PATH``: on standard error when the file was standard output itself, so the data stays clean."""
    from planner.files import written_in_place

    print(f"wrote {path}{note}", file=sys.stderr if written_in_place(path) else sys.stdout, flush=True)


def _print_check_summary(scenario, result) -> None:
    p = result.plan
    if p is not None:
        print(f"{scenario.name}: plan ({p.algorithm}, seed {p.seed}): {'feasible' if p.feasible else 'INFEASIBLE'}, "
              f"cost {p.cost:.4f}, {p.length:.0f} m, {p.time:.2f} s")
    else:
        v = result.stage_verdicts.get("plan") or result.stage_verdicts.get("trajectory") or \
            result.stage_verdicts.get("track")
        first = result.subject.description + (f": {'feasible' if v.feasible else 'INFEASIBLE'}" if v else "")
        if v is not None and v.metrics.get("min_clearance_m") is not None:
            first += f", min clearance {v.metrics['min_clearance_m']:.1f} m"
        if v is not None and not v.feasible:
            first += f" ({v.first_reason()})"
        print(f"{scenario.name}: {first}")
        for note in result.subject.notes:
            print(f"{scenario.name}: note: {note}")
    s = result.smoothing
    if s is not None:
        traj = s.trajectory
        extra = f", {traj.duration:.1f} s of flight" if traj is not None else ""
        print(f"{scenario.name}: trajectory: {s.status.value}{extra}, solved in {s.stats().get('total_time_s', float('nan')):.2f} s")
    if result.flight is not None:
        m = result.verdict.metrics
        print(f"{scenario.name}: flight: {result.flight.end.value}; min clearance {m['min_clearance_m']:.1f} m, "
              f"cross-track error max {m['cross_track_error_max_m']:.2f} m, max tilt {m['max_tilt_deg']:.1f} deg, "
              f"{m['flight_time_s']:.1f} s flown in {result.timings.get('fly_s', float('nan')):.2f} s"
              + (f" (worst of the wind draws: draw {result.wind_study.worst.index})" if result.wind_study else ""))
        m = result.verdict.metrics
        print(f"{scenario.name}: energy: {m['energy_needed_wh']:.1f} Wh needed with the reserve, of "
              f"{m['battery_wh']:g} Wh usable; max speed {m['max_speed_mps']:.1f} m/s")
    if result.wind_study is not None:
        print(f"{scenario.name}: wind: {result.wind_study.summary()}")
    print(f"{scenario.name}: verdict: {'FEASIBLE' if result.feasible else 'INFEASIBLE'}")


#: How far (m) a trajectory's first point may be from the scenario's start.
START_TOLERANCE = 2.0


def _cmd_fly(args) -> int:
    from flightcheck.limits import FlightLimits
    from flightcheck.stages import fly_stage
    from flightcheck.trajectory import Trajectory, check_flight_time

    scenario = _load_scenario(args.scenario)
    _note_endpoints_at_limits(scenario)
    trajectory = check_flight_time(Trajectory.read(args.trajectory), args.trajectory)
    offset = math.dist(trajectory.p[0], scenario.start)  # no overflow warning for a point at 1e308
    if offset > START_TOLERANCE:
        raise InputError(f"{args.trajectory}: first row ({', '.join(f'{c:.1f}' for c in trajectory.p[0])}) is "
                         f"{offset:.1f} m from the scenario's start; expected within {START_TOLERANCE:g} m")
    from flightcheck.seeds import RunSeeds

    flown = fly_stage(scenario, trajectory, FlightLimits.of(scenario), wind=args.wind, turbulence=args.turbulence,
                      rng=RunSeeds.of_check(args.seed).gusts)
    flight, verdict = flown.output, flown.verdict
    m = verdict.metrics
    print(f"{scenario.name}: {flight.end.value} after {flight.duration:.1f} s (simulated in {flight.wall_time:.2f} s); "
          f"min clearance {m['min_clearance_m']:.1f} m, cross-track error max {m['cross_track_error_max_m']:.2f} m; "
          f"verdict: {'FEASIBLE' if verdict.feasible else 'INFEASIBLE'}", flush=True)
    if args.output is not None:
        flight.write_csv(args.output)
        _say_wrote(args.output)
    return _exit_status(verdict.feasible, verdict.violations)


def _cmd_smooth(args) -> int:
    from flightcheck.limits import FlightLimits
    from flightcheck.plan_file import read_plan
    from flightcheck.smoothing import smooth

    scenario = _load_scenario(args.scenario)
    waypoints = read_plan(args.plan, scenario)
    res = smooth(scenario, waypoints, limits=FlightLimits.of(scenario), dt=args.dt, max_repairs=args.max_repairs)
    print(f"{scenario.name}: {res.message}; {res.n_knots} knots, {res.n_variables} variables, {res.n_constraints} "
          f"constraints, {res.iterations} IPOPT iterations, solve {res.solve_time:.2f} s, total {res.total_time:.2f} s",
          flush=True)
    if args.output is not None and res.trajectory is not None:
        if args.output.suffix.lower() == ".json":
            res.trajectory.to_json(args.output)
        else:
            res.trajectory.write_csv(args.output)
        _say_wrote(args.output, "" if res.feasible else " (infeasible: for inspection, not for flight)")
    if not res.feasible:
        reason = _reason(res.report.violations[0]) if res.report is not None and res.report.violations else res.message
        print(f"flightcheck: infeasible: {reason}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return EXIT_FEASIBLE


def _algorithm_list(text: str | None, command: str, names: list[str]) -> list[str] | None:
    """``--algorithms a,b`` as names of ``names`` (None: every registered optimizer), or an :class:`InputError`."""
    if text is None:
        return None
    algorithms = [a.strip() for a in text.split(",") if a.strip()]
    if not algorithms:
        raise InputError(f"{command}: argument --algorithms: expected names separated by commas (of "
                         f"{', '.join(names)}), got {text!r}")
    for a in algorithms:
        if a not in names:
            raise InputError(f"{command}: argument --algorithms: unknown algorithm {a!r}; expected one of "
                             f"{', '.join(names)}")
    return algorithms


def _cmd_functions(args) -> int:
    from flightcheck.batch import PAPER_ALGORITHMS

    from planner import optimizers

    algorithms = _algorithm_list(args.algorithms, "functions", optimizers.names())
    return _functions_batch(args, algorithms or (list(PAPER_ALGORITHMS) if args.preset == "paper" else None))


def _functions_batch(args, algorithms) -> int:
    from flightcheck.batch import run_function_batch

    variants = ["plain", "shifted"] if args.preset == "paper" else ["shifted" if args.shifted else "plain"]
    worker_wait = _worker_wait("functions", args)
    progress = _Progress("functions")
    outcome = run_function_batch(dims=args.dims, runs=args.runs, variants=variants, algorithms=algorithms,
                                 pop_size=args.pop_size, iterations=args.iterations, seed=args.seed,
                                 output_dir=args.output_dir, workers=args.workers, scheduler=args.scheduler,
                                 worker_wait=worker_wait, resume=args.resume, progress=progress,
                                 log=_batch_log("functions"))
    progress.close()
    print(f"functions: {outcome.computed} run(s) now, {outcome.skipped} recorded before, {outcome.wall_time:.1f} s")
    _print_files(outcome.files)
    return EXIT_FEASIBLE


def _worker_wait(command: str, args) -> float:
    """``--worker-wait`` or its default; an :class:`InputError` when it is given without ``--scheduler``."""
    from flightcheck.batch.executor import DEFAULT_WORKER_WAIT

    if args.worker_wait is None:
        return DEFAULT_WORKER_WAIT
    if args.scheduler is None:
        raise InputError(f"{command}: --worker-wait is the wait for a Dask worker; it needs --scheduler")
    return args.worker_wait


def _batch_log(label: str):
    return lambda text: print(f"{label}: {text}", file=sys.stderr, flush=True)


def _print_files(files: dict) -> None:
    shown = [str(p) for name, p in files.items() if not name.endswith(".png")]
    figures = sum(name.endswith(".png") for name in files)
    print(f"wrote {', '.join(shown)}" + (f" and {figures} figures" if figures else ""))


def _cmd_batch(args) -> int:
    from flightcheck.batch import EQUAL_BUDGET, PAPER_ALGORITHMS, PAPER_CASES, Settings, run_batch
    from flightcheck.reporting.batch import claim_cells, md_table

    preset = args.preset == "paper"
    scenarios = args.scenarios or (list(PAPER_CASES) if preset else None)
    if not scenarios:
        raise InputError("batch: give at least one SCENARIO, or --preset paper")
    worker_wait = _worker_wait("batch", args)
    from planner.planning import algorithms as planners

    # the default pipeline too: a batch of what `check` plans with, beside the optimizers alone
    algorithms = _algorithm_list(args.algorithms, "batch", planners()) or (list(PAPER_ALGORITHMS) if preset else None)
    protocol = args.protocol or ("both" if preset else "paper")
    protocols = ["paper", "budget"] if protocol == "both" else [protocol]
    if args.max_nfev is not None and protocol == "paper":
        raise InputError("batch: --max-nfev sets the equal-budget protocol's budget; use it with --protocol budget "
                         "or --protocol both")
    if args.iterations is not None and protocol == "budget":
        raise InputError("batch: --iterations sets the paper protocol's T; the budget protocol has no iteration "
                         "limit (use --max-nfev)")
    stage = args.stage or "plan"
    if stage != "fly" and (args.wind_samples or args.wind is not None or args.turbulence):
        raise InputError("batch: --wind-samples, --wind and --turbulence need --stage fly")
    settings = Settings(stage=stage, pop_size=args.pop_size or 30, iterations=args.iterations or 200,
                        budget=args.max_nfev or EQUAL_BUDGET, seed=1 if args.seed is None else args.seed,
                        wind_samples=args.wind_samples or 1, wind=args.wind,
                        turbulence=args.turbulence, trace_memory=args.trace_memory)
    scenarios = [_load_scenario(s) for s in scenarios]
    progress = _Progress("batch")
    outcome = run_batch(scenarios, algorithms=algorithms, runs=args.runs or 30, protocols=protocols,
                        settings=settings, output_dir=args.output_dir, workers=args.workers,
                        scheduler=args.scheduler, worker_wait=worker_wait, resume=args.resume, progress=progress,
                        log=_batch_log("batch"))
    progress.close()
    print(f"batch: {outcome.computed} run(s) now, {outcome.skipped} recorded before, {outcome.wall_time:.1f} s")
    for r in outcome.summary:
        extra = f", passed {100 * r['pass_rate']:.0f} %" if r.get("pass_rate") is not None else ""
        vs = f", vs SCHHO {r['vs_schho']} (p {r['p_value']:.2g})" if r.get("p_value") is not None else ""
        std = "one run: no std" if r["std_cost"] is None else f"std {r['std_cost']:.4f}"
        print(f"{r['scenario']} [{r['protocol']}] {r['algorithm']}: mean cost {r['mean_cost']:.4f} "
              f"({std}), feasible {100 * r['feasible_rate']:.0f} %{extra}, "
              f"{r['mean_time_s']:.3f} s per run{vs}")
    for p, claims in outcome.claims.items():
        print(f"\nclaims, {p} protocol:")
        print(md_table(("claim (paper)", "measured", "within the paper's range", "verdict"),
                       [claim_cells(c) for c in claims]))
    _print_files(outcome.files)
    return EXIT_FEASIBLE


class _Progress:
    """Counts and ETA on stderr: one rewritten line on a terminal, a line per 10 % otherwise."""

    def __init__(self, label: str):
        import time

        self.label = label
        self.start = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self._clock = time.perf_counter

    def __call__(self, done: int, total: int) -> None:
        elapsed = self._clock() - self.start
        eta = elapsed / done * (total - done) if done else float("nan")
        text = f"{self.label}: {done}/{total} runs, {elapsed:.0f} s elapsed, ETA {eta:.0f} s"
        if self.tty:
            print("\r" + text, end="", file=sys.stderr, flush=True)
        else:
            decile = done * 10 // max(total, 1)
            if decile != self.last_decile:
                self.last_decile = decile
                print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=sys.stderr)


_COMMANDS = {"scenarios": _cmd_scenarios, "plan": _cmd_plan, "functions": _cmd_functions, "check": _cmd_check,
             "verify": _cmd_verify, "export": _cmd_export, "fly": _cmd_fly, "smooth": _cmd_smooth}
_COMMANDS["batch"] = _cmd_batch
