"""The `sensorless` command: argument parsing and printing only (no physics here).

Exit status (README's table): 0 success; 1 an internal error (a bug: traceback); 2 a user
mistake, including an --out that cannot be written (one line on stderr, nothing written);
3 a run that diverged (what was computed is saved and marked partial); 4 an OS error while
writing results or printing (one line naming the path and the OS's reason); 130
interrupted (Ctrl-C); 143 terminated (SIGTERM, e.g. by `timeout`: temporary output removed
as for Ctrl-C); 141 stdout or stderr closed early (`sensorless list | head -1`):
quiet, as Unix tools are.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from . import scenarios
from .errors import ConfigError, printable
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
               "  sensorless list",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list the registered scenarios")
    run = sub.add_parser("run", help="run one scenario and write its time series",
                         description="Run one scenario (a registered name or a TOML file).")
    run.add_argument("scenario", help="registered name (see 'sensorless list') or path to a .toml")
    run.add_argument("--out", default=None, help="output folder (default: ./out/SCENARIO)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a setting, e.g. --set controller.eta=0.05 (repeatable)")
    rep = sub.add_parser("reproduce", help="reproduce the paper's Figs. 2-4 with their data",
                         description="Run the paper's scenarios and write fig2-4.png, "
                                     "metrics.json and one folder of data per scenario.")
    rep.add_argument("--out", default="reproduce-out", help="output folder (default: ./reproduce-out)")
    cmp = sub.add_parser("compare", help="compare estimators and controllers on one scenario",
                         description="Run estimator x controller combinations on one scenario "
                                     "and write comparison.csv, comparison.md and overlay "
                                     "figures. Default: every estimator with the paper's "
                                     "controller, and every controller with GPI k=2. Given "
                                     "both lists, every pair runs.")
    cmp.add_argument("scenario", help="registered name (see 'sensorless list') or path to a .toml")
    cmp.add_argument("--estimators", nargs="+", default=None, metavar="NAME",
                     help="estimators, e.g. gpi-k2 momentum oracle (default: all; an "
                          "unknown name lists the known ones)")
    cmp.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                     help="controllers, e.g. adaptive-hybrid pd-pi (default: all; an "
                          "unknown name lists the known ones)")
    cmp.add_argument("--out", default=None, help="output folder (default: ./compare-out/SCENARIO)")
    cmp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a setting of the scenario for every combination (repeatable)")
    return parser


def _report_partial(result, directory):
    print(f"sensorless: run diverged: {result.status}", file=sys.stderr)
    print(f"sensorless: PARTIAL RUN saved in {printable(directory)} (run.json says "
          f"\"complete\": false; file PARTIAL holds the status)", file=sys.stderr)


def cmd_list(args) -> int:
    width = max(len(name) for name in scenarios.names())
    for name in scenarios.names():
        print(f"{name:<{width}}  {scenarios.describe(name)}")
    return 0


def cmd_run(args) -> int:
    from .metrics import format_table, lift_off_report
    from .simulate import prepare, simulate

    scenario = scenarios.load(args.scenario, args.overrides)
    out = Path(args.out) if args.out else Path("out") / scenario.name
    check_location(out)
    prepare(scenario)  # every mistake refused before anything is created
    start = time.perf_counter()
    with output_folder(out) as tmp:  # proves `out` writable, then swaps it in whole
        result = simulate(scenario)
        elapsed = time.perf_counter() - start
        result.write_files(tmp)
    shown = printable(out)
    if not result.complete:
        _report_partial(result, shown)
        return EXIT_DIVERGED
    print(f"{scenario.name}: {scenario.observer.design_label()}, model "
          f"'{scenario.observer.model}'; {len(result.t)} samples, {elapsed:.2f} s")
    print(format_table(result))
    if lift_off_report(result):
        print(lift_off_report(result))
    print(f"wrote {shown}/timeseries.csv, scenario.toml, result.npz, run.json")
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
    # the whole folder is one unit: it appears (or replaces an earlier one) only when
    # every scenario, figure and metrics.json is written; manifest.json is written last
    with output_folder(out) as tmp:
        for name, scenario in paper.items():
            start = time.perf_counter()
            result = simulate(scenario)
            result.save(tmp / name)
            if not result.complete:
                (tmp / "PARTIAL").write_text(f"PARTIAL: {name}: {result.status}; the later "
                                             "scenarios, figures and metrics.json were not made\n",
                                             encoding="utf-8")
                break
            results[name] = result
            metrics[name] = summary(result)
            obs = scenario.observer
            print(f"\n{name} ({time.perf_counter() - start:.2f} s): {obs.design_label()}, "
                  f"model '{obs.model}'")
            print(format_table(result, references.get(name)))
        else:
            paths = write_paper_figures(results, tmp)
            metrics["spec_reference"] = {f"{a}-{b}": dict(zip(
                ("max_abs_force_tracking_N", "max_abs_force_estimation_N",
                 "max_tip_position_error_mm", "max_abs_orientation_error_deg"), v))
                for (a, b), v in SPEC_REFERENCE.items()}
            (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2), encoding="utf-8")
    if not result.complete:
        _report_partial(result, printable(out / name))
        return EXIT_DIVERGED
    print("\n(in parentheses: the independent prototype of spec §9)")
    print(f"wrote {', '.join(p.name for p in paths)}, metrics.json and "
          f"{', '.join(scenarios.PAPER)}/timeseries.csv in {printable(out)}")
    return 0


def cmd_compare(args) -> int:
    from .compare import command

    return command(args)


COMMANDS = {"list": cmd_list, "run": cmd_run, "reproduce": cmd_reproduce, "compare": cmd_compare}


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
        code = COMMANDS[args.command](args)
        sys.stdout.flush()  # a full disk or closed pipe on stdout shows here, not at exit
        return code
    except ConfigError as exc:
        _say(f"sensorless: error: {exc}")
        return EXIT_USAGE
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
