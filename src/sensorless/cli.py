"""The `sensorless` command: argument parsing and printing only (no physics here).

Exit status (README's table): 0 success; 1 an internal error (a bug: traceback); 2 a user
mistake, including an --out that cannot be written (one line on stderr, nothing written);
3 a run that diverged (what was computed is saved and marked partial), or a loop the
stability check finds unstable (`check`; `run` then writes nothing); 4 an OS error while
writing results or printing (one line naming the path and the OS's reason); 130
interrupted (Ctrl-C); 143 terminated (SIGTERM, e.g. by `timeout`: temporary output removed
as for Ctrl-C); 141 stdout or stderr closed early (`sensorless list | head -1`):
quiet, as Unix tools are.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import textwrap
import time
from importlib import metadata
from pathlib import Path

from . import scenarios
from .errors import ConfigError, printable
from .stability import UnstableError
from .outdir import OutputError, check_location, output_folder

EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_OUTPUT = 4
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143  # 128 + SIGTERM
EXIT_PIPE = 141  # 128 + SIGPIPE, what a shell shows for a tool stopped by a closed pipe


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as for every other user mistake
        self.exit(EXIT_USAGE, f"sensorless: error: {message} (see 'sensorless --help')\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sensorless",
        description="Position/force control of a robot arm without force and velocity "
                    "sensors (GPI observer + adaptive hybrid controller).",
        epilog="Examples:\n  sensorless reproduce --out paper\n"
               "  sensorless run paper-fig4 --set observer.model=nominal --out run1\n"
               "  sensorless run my_scenario.yaml   # scenario files: TOML or YAML\n"
               "  sensorless list",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"sensorless {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list the registered scenarios")
    sub.add_parser("robots", help="list the example-robot-data arms a [robot] table can name",
                   description="The serial arms of example-robot-data usable as "
                               "urdf = \"example-robot-data/NAME\" in a [robot] table of kind "
                               "\"urdf\", loaded with the tool frame and locked joints shown "
                               "(needs the optional packages pin and example-robot-data).")
    run = sub.add_parser("run", help="run one scenario and write its time series",
                         description="Run one scenario (a registered name or a TOML/YAML "
                                     "file) and write timeseries.csv, scenario.toml, "
                                     "result.npz, run.json and metrics.json.",
                         epilog=METRIC_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("scenario", help=SCENARIO_HELP)
    run.add_argument("--out", default=None, help="output folder (default: ./out/SCENARIO)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a setting, e.g. --set controller.eta=0.05 (repeatable)")
    _output_flags(run)
    run.add_argument("--check", dest="check", action=argparse.BooleanOptionalAction,
                     default=True,
                     help="run the stability check first and refuse a loop it finds unstable "
                          "(exit 3, nothing written; see 'sensorless check'); on by default, "
                          "--no-check runs the loop anyway")
    run.add_argument("--no-plots", dest="plots", action="store_false",
                     help="skip the figures (default: fig2.png, fig3.png, fig4.png with a "
                          "parameter change)")
    chk = sub.add_parser("check", help="check the closed loop's stability before running it",
                         description="Linearise the closed loop as it runs (plant, observer, "
                                     "controller, sampling, zero-order hold, RK4) at points of "
                                     "the reference path, reached along it, confirm growing "
                                     "modes in the loop and print each point's spectral "
                                     "radius and its growing and fastest modes, then the "
                                     "verdict (docs/spatial.md). Exit status 0 stable, 3 "
                                     "unstable. `run` makes the same check first.")
    chk.add_argument("scenario", help=SCENARIO_HELP)
    chk.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a setting, e.g. --set plant.substeps=2 (repeatable)")
    chk.add_argument("--points", type=int, default=None, metavar="N",
                     help="instants along the reference path before refinement (default: 9, "
                          "the first at t = 0, the last where the reference comes to rest)")
    _output_flags(chk)
    rep = sub.add_parser("reproduce", help="reproduce the paper's Figs. 2-4 with their data",
                         description="Run the paper's scenarios and write fig2-4.png, "
                                     "metrics.json and one folder of data per scenario.")
    rep.add_argument("--out", default="reproduce-out", help="output folder (default: ./reproduce-out)")
    _output_flags(rep)
    rep.epilog, rep.formatter_class = METRIC_HELP, argparse.RawDescriptionHelpFormatter
    cmp = sub.add_parser("compare", help="compare estimators and controllers on one scenario",
                         description="Run estimator x controller combinations on one scenario "
                                     "and write comparison.csv, comparison.md and overlay "
                                     "figures. Default: every estimator with the paper's "
                                     "controller, and every controller with GPI k=2. Given "
                                     "both lists, every pair runs.")
    cmp.add_argument("scenario", help=SCENARIO_HELP)
    cmp.add_argument("--estimators", nargs="+", default=None, metavar="NAME",
                     help="estimators, e.g. gpi-k2 momentum oracle (default: all; an "
                          "unknown name lists the known ones)")
    cmp.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                     help="controllers, e.g. adaptive-hybrid pd-pi (default: all; an "
                          "unknown name lists the known ones)")
    cmp.add_argument("--sensing", nargs="+", default=None, metavar="CONDITION",
                     help="sensing conditions, each a set of rows: ideal, paper-realistic "
                          "(default: both), scenario (the scenario's own [sensing])")
    cmp.add_argument("--recovery", nargs="+", default=None, metavar="NAME",
                     help="force recovery of every estimator: eq25 (default), least-squares, "
                          "h-weighted, own (each kind's own); several give a set of rows each")
    cmp.add_argument("--out", default=None, help="output folder (default: ./compare-out/SCENARIO)")
    cmp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a setting of the scenario for every combination (repeatable)")
    _output_flags(cmp)
    _list_compare_names(cmp)
    for register in EXTRA_COMMANDS:
        register(sub)
    from .animate import add_animate_command
    from .plots import add_plot_command

    COMMANDS["plot"] = add_plot_command(sub)
    COMMANDS["animate"] = add_animate_command(sub)
    from .sweep.command import register as register_sweep  # sweep, sweep-plot

    COMMANDS.update(register_sweep(sub))
    return parser


SCENARIO_HELP = ("registered name (see 'sensorless list') or path to a scenario file "
                 "(.toml, or .yaml/.yml with PyYAML)")
METRIC_HELP = textwrap.fill(
    "Figures printed per time window: max|lam-lam_des| and max|lam_hat-lam|: the largest "
    "absolute force error, N (with m > 1 constraints, one figure per constraint); tip err: "
    "the largest Euclidean distance between the tool point and its desired position, "
    "(x, y) for a planar arm, (x, y, z) for a spatial one, mm; phi err (planar): the "
    "largest abs(phi_tool - phi_tool_des), orient err (spatial): the largest rotation "
    "angle of R_des^T R, degrees. metrics.json holds these and more (definitions: "
    "sensorless.metrics.DEFINITIONS).", 79)


def _version() -> str:
    try:
        return metadata.version("sensorless")
    except metadata.PackageNotFoundError:
        return "unknown"


def _output_flags(parser):
    parser.add_argument("--quiet", "-q", action="store_true",
                        help="print nothing on stdout and no progress (errors still on stderr)")
    parser.add_argument("--json", action="store_true",
                        help="print one machine-readable JSON summary on stdout instead of tables")


def _list_compare_names(parser):
    """`compare --help` lists the known names; built when asked for (it imports compare)."""
    plain = parser.format_help

    def format_help():
        from . import compare

        return (plain() + "\nestimators: " + ", ".join(compare.estimators())
                + "\ncontrollers: " + ", ".join(compare.controller_rows()) + "\n")

    parser.format_help = format_help


def jsonable(value):
    """Plain JSON values: tuples to lists, non-finite floats to None (JSON has no inf)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:  # numpy scalars
        return jsonable(value.item())
    return value


def say(args, *lines):
    """Print human-readable output unless --quiet or --json."""
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        for line in lines:
            print(line)


def progress(args, text):
    """One progress line on stderr unless --quiet."""
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr, flush=True)


def stderr_is_terminal() -> bool:
    return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


def announce_compilation(args):
    """Say once, on stderr, that the first run compiles (numba's cache is cold).

    Only on a terminal: where stderr is captured (scripts, CI logs, tests), its first line
    stays the diagnostic of a mistake or a divergence. Call it after the scenario has been
    validated, so that a mistake still gets exactly one line."""
    from . import NUMBA_CACHE, _numba_cache

    if stderr_is_terminal() and _numba_cache.is_cold(NUMBA_CACHE):
        progress(args, "compiling the closed loop (first run only, about 20 s)")


def with_invocation(result, args):
    """The Result with the command line, overrides and UTC time added to its provenance."""
    from .provenance import invocation

    extra = invocation(getattr(args, "argv", None), getattr(args, "overrides", ()))
    return dataclasses.replace(result, provenance={**result.provenance, **extra})


def _report_partial(result, directory):
    print(f"sensorless: run diverged: {result.status}", file=sys.stderr)
    print(f"sensorless: PARTIAL RUN saved in {printable(directory)} (run.json says "
          f"\"complete\": false; file PARTIAL holds the status)", file=sys.stderr)


def cmd_list(args) -> int:
    width = max(len(name) for name in scenarios.names())
    for name in scenarios.names():
        print(f"{name:<{width}}  {scenarios.describe(name)}")
    return 0


def cmd_robots(args) -> int:
    from .robots import erd
    from .robots.urdf import _pinocchio, erd_robots_dir

    _pinocchio(), erd_robots_dir()  # the optional packages, else one line and exit 2
    rows = erd.arms()
    print(f"{'NAME':<8} {'JOINTS':>6}  {'TOOL_FRAME':<24} {'LOCKED':<22} DESCRIPTION")
    for row in rows:
        arm = row.arm
        locked = ", ".join(arm.locked) or "-"
        if row.problem is not None:
            print(f"{arm.name:<8} {'-':>6}  {arm.tool_frame:<24} {locked:<22} cannot be loaded: "
                  f"{row.problem}")
            continue
        extra = (f"; continuous: {', '.join(f'q{j + 1}' for j, c in enumerate(row.continuous) if c)}"
                 if any(row.continuous) else "")
        print(f"{arm.name:<8} {row.n:>6}  {arm.tool_frame:<24} {locked:<22} {arm.description}"
              f"{extra}")
    aliases = ", ".join(f"{a} = {n}" for a, n in erd.ALIASES.items())
    print(f"\nuse: [robot] kind = \"urdf\", urdf = \"example-robot-data/NAME\", "
          f"tool_frame = \"TOOL_FRAME\", locked = {{ ... = 0.0 }} as listed ({aliases})")
    return 0


def cmd_run(args) -> int:
    from .metrics import format_table, lift_off_report, summary
    from .simulate import prepare, simulate

    scenario = scenarios.load(args.scenario, args.overrides)
    out = Path(args.out) if args.out else Path("out") / scenario.name
    check_location(out)
    prepare(scenario)  # every mistake refused before anything is said or created
    announce_compilation(args)
    if args.check:  # an unstable loop is refused before anything is created
        from .stability import UnstableError, check

        report = check(scenario)
        if not report.stable:
            _say(f"sensorless: error: {UnstableError(report)}")
            return EXIT_DIVERGED
        if not report.checked:
            _say(f"sensorless: warning: stability check: {report.not_checked}")
    start = time.perf_counter()
    written = ["timeseries.csv", "scenario.toml", "result.npz", "run.json", "metrics.json"]
    with output_folder(out) as tmp:  # proves `out` writable, then swaps it in whole
        result = with_invocation(simulate(scenario, check=False), args)  # checked above
        elapsed = time.perf_counter() - start
        result.write_files(tmp)
        metrics = summary(result)
        (tmp / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=2),
                                          encoding="utf-8")
        if args.plots and result.complete:
            from .plots import run_figures, save_figure

            written += [save_figure(fig, tmp / f"{name}.png").name
                        for name, fig in run_figures(result).items()]
    if args.json:
        print(json.dumps(jsonable({"command": "run", "out": str(out), "complete": result.complete,
                                   "status": result.status, "runtime_s": elapsed,
                                   "metrics": metrics}), indent=2))
    shown = printable(out)
    if not result.complete:
        _report_partial(result, shown)
        return EXIT_DIVERGED
    say(args, f"{scenario.name}: {scenario.observer.design_label()}, model "
              f"'{scenario.observer.model}'; {len(result.t)} samples, {elapsed:.2f} s",
        format_table(result), *([lift_off_report(result)] if lift_off_report(result) else []),
        f"wrote {shown}/{', '.join(written)}")
    return 0


def cmd_reproduce(args) -> int:
    from .metrics import SPEC_REFERENCE, format_table, summary
    from .plots import write_paper_figures
    from .simulate import prepare, simulate

    out = Path(args.out)
    check_location(out)
    paper = {name: scenarios.load(name) for name in scenarios.PAPER}
    for scenario in paper.values():
        prepare(scenario)
    results, metrics = {}, {}
    references = {
        "paper-fig2-3": {w: v for w, v in SPEC_REFERENCE.items() if w[1] <= 2.5},
        "paper-fig4": SPEC_REFERENCE,
    }
    announce_compilation(args)
    # the whole folder is one unit: it appears (or replaces an earlier one) only when
    # every scenario, figure and metrics.json is written; manifest.json is written last
    with output_folder(out) as tmp:
        for i, (name, scenario) in enumerate(paper.items()):
            progress(args, f"[{i + 1}/{len(paper)}] running {name}")
            start = time.perf_counter()
            result = with_invocation(simulate(scenario, check=False), args)  # checked above
            result.save(tmp / name)
            if not result.complete:
                (tmp / "PARTIAL").write_text(f"PARTIAL: {name}: {result.status}; the later "
                                             "scenarios, figures and metrics.json were not made\n",
                                             encoding="utf-8")
                break
            results[name] = result
            metrics[name] = summary(result)
            obs = scenario.observer
            say(args, f"\n{name} ({time.perf_counter() - start:.2f} s): {obs.design_label()}, "
                      f"model '{obs.model}'", format_table(result, references.get(name)))
        else:
            from .animate import write_setup_figure

            paths = write_paper_figures(results, tmp)
            paths.append(write_setup_figure(results["paper-fig2-3"], tmp / "setup.png"))
            metrics["spec_reference"] = {f"{a}-{b}": dict(zip(
                ("max_abs_force_tracking_N", "max_abs_force_estimation_N",
                 "max_tip_position_error_mm", "max_abs_orientation_error_deg"), v))
                for (a, b), v in SPEC_REFERENCE.items()}
            from .identification_figures import write_comparison  # issue 13

            extra, metrics["identification"] = write_comparison(
                tmp, lambda sc: with_invocation(simulate(sc), args))
            paths.extend(extra)
            (tmp / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=2),
                                              encoding="utf-8")
    if not result.complete:
        _report_partial(result, printable(out / name))
        return EXIT_DIVERGED
    say(args, "\n(in parentheses: the independent prototype of spec §9, whose tip error is "
              "the larger of abs(x - x_des) and abs(y - y_des), about 8 % below the Euclidean "
              "distance shown here)",
        f"wrote {', '.join(p.name for p in paths)}, metrics.json and "
        f"{', '.join(scenarios.PAPER)}/timeseries.csv in {printable(out)}")
    if args.json:
        print(json.dumps(jsonable({"command": "reproduce", "out": str(out), "metrics": metrics,
                                   "figures": [str(p) for p in paths]}), indent=2))
    return 0


def cmd_compare(args) -> int:
    from .compare import command

    return command(args)


def cmd_check(args) -> int:
    from .stability import POINTS, check

    scenario = scenarios.load(args.scenario, args.overrides)
    points = POINTS if args.points is None else args.points
    if not (isinstance(points, int) and 1 <= points <= 1000):
        raise ConfigError("--points", points, "allowed: a whole number from 1 to 1000")
    from .simulate import prepare

    prepare(scenario)  # every mistake refused before anything is said
    announce_compilation(args)
    report = check(scenario, points)
    if args.json:
        print(json.dumps(jsonable(report.as_dict()), indent=2))
    else:
        say(args, f"{scenario.name}: the closed loop linearised at rest on the reference path "
                  f"(rates 1/s, > 0 grows; frequencies Hz)", report.table())
    return 0 if report.stable else EXIT_DIVERGED


COMMANDS = {"list": cmd_list, "robots": cmd_robots, "run": cmd_run, "check": cmd_check,
            "reproduce": cmd_reproduce, "compare": cmd_compare}


def _register_extra(sub):
    """Commands that live in their own modules: each has register(sub) -> handler."""
    from . import export, report

    for module in (export, report):
        name, handler = module.register(sub, _Parser)
        COMMANDS[name] = handler


EXTRA_COMMANDS = [_register_extra]


def _quiet_stdout():
    """Point stdout at /dev/null so that the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _say(line: str) -> None:
    try:
        print(line, file=sys.stderr)
    except OSError:  # stderr itself is gone
        pass


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that output_folder cleans up as on Ctrl-C."""


def _on_sigterm(signum, frame):
    raise _Terminated


def main(argv=None) -> int:
    import signal
    import threading

    # The parser imports matplotlib; its C extensions are initialised before the handler
    # exists: a SIGTERM raised inside an extension's initialisation breaks the interpreter
    # (ImportError, then a fatal error at exit) instead of cleaning up. Until here SIGTERM
    # has its default action, which leaves nothing behind either.
    import matplotlib  # noqa: F401
    import numpy  # noqa: F401

    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    else:
        previous = None
    try:
        return _main(argv)
    except _Terminated:
        _say("sensorless: terminated")
        return EXIT_TERMINATED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        args.argv = sys.argv[1:] if argv is None else list(argv)
        code = COMMANDS[args.command](args)
        sys.stdout.flush()  # a full disk or closed pipe on stdout shows here, not at exit
        return code
    except ConfigError as exc:
        _say(f"sensorless: error: {exc}")
        return EXIT_USAGE
    except UnstableError as exc:  # the stability check before a run (one line)
        _say(f"sensorless: error: {exc}")
        return EXIT_DIVERGED
    except BrokenPipeError:  # `sensorless list | head -1`: stop quietly
        _quiet_stdout()
        return EXIT_PIPE
    except OutputError as exc:
        _say(f"sensorless: error: {exc}")
        return EXIT_OUTPUT
    except OSError as exc:  # printing to stdout (e.g. /dev/full) or another write
        where = printable(os.fsdecode(exc.filename), 100) if exc.filename else "stdout"
        _quiet_stdout()
        _say(f"sensorless: error: {where}: cannot be written: {exc.strerror or exc}")
        return EXIT_OUTPUT
    except KeyboardInterrupt:
        _say("sensorless: interrupted")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
