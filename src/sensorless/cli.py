"""The `sensorless` command: argument parsing and printing only (no physics here).

Exit status: 0 success, 2 a user mistake (one line on stderr, no traceback), 3 a run that
diverged (what was computed is saved and marked partial).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from . import scenarios
from .atomic import write_text
from .errors import ConfigError

EXIT_USAGE = 2
EXIT_DIVERGED = 3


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
    from .sweep.command import register as register_sweep  # sweep, sweep-plot

    COMMANDS.update(register_sweep(sub))
    return parser


def _writable(directory: Path) -> Path:
    """Check that `directory` can be created and written, without creating anything yet
    (a run that fails validation must leave no folder behind)."""
    existing = directory
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError("--out", str(directory), f"cannot be written ('{existing}' is not a folder)")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError("--out", str(directory), f"cannot be written (no permission in '{existing}')")
    return directory


def _report_partial(result, directory):
    print(f"sensorless: run diverged: {result.status}", file=sys.stderr)
    print(f"sensorless: partial results (marked PARTIAL) in {directory}", file=sys.stderr)


def cmd_list(args) -> int:
    width = max(len(name) for name in scenarios.names())
    for name in scenarios.names():
        print(f"{name:<{width}}  {scenarios.describe(name)}")
    return 0


def cmd_run(args) -> int:
    from .metrics import format_table, lift_off_report
    from .simulate import simulate

    scenario = scenarios.load(args.scenario, args.overrides)
    out = _writable(Path(args.out) if args.out else Path("out") / scenario.name)
    start = time.perf_counter()
    result = simulate(scenario)
    elapsed = time.perf_counter() - start
    result.save(out)
    if not result.complete:
        _report_partial(result, out)
        return EXIT_DIVERGED
    print(f"{scenario.name}: {scenario.observer.design_label()}, model "
          f"'{scenario.observer.model}'; {len(result.t)} samples, {elapsed:.2f} s")
    print(format_table(result))
    if lift_off_report(result):
        print(lift_off_report(result))
    print(f"wrote {out}/timeseries.csv, scenario.toml, result.npz, run.json")
    return 0


def cmd_reproduce(args) -> int:
    from .metrics import SPEC_REFERENCE, format_table, summary
    from .plots import write_paper_figures
    from .simulate import simulate

    out = _writable(Path(args.out))
    results, metrics = {}, {}
    references = {
        "paper-fig2-3": {w: v for w, v in SPEC_REFERENCE.items() if w[1] <= 2.5},
        "paper-fig4": SPEC_REFERENCE,
    }
    for name in scenarios.PAPER:
        scenario = scenarios.load(name)
        start = time.perf_counter()
        result = simulate(scenario)
        result.save(out / name)
        if not result.complete:
            _report_partial(result, out / name)
            return EXIT_DIVERGED
        results[name] = result
        metrics[name] = summary(result)
        obs = scenario.observer
        print(f"\n{name} ({time.perf_counter() - start:.2f} s): {obs.design_label()}, "
              f"model '{obs.model}'")
        print(format_table(result, references.get(name)))
    paths = write_paper_figures(results, out)
    metrics["spec_reference"] = {f"{a}-{b}": dict(zip(
        ("max_abs_force_tracking_N", "max_abs_force_estimation_N", "max_tip_position_error_mm",
         "max_abs_orientation_error_deg"), v)) for (a, b), v in SPEC_REFERENCE.items()}
    write_text(out / "metrics.json", json.dumps(metrics, indent=2))
    print("\n(in parentheses: the independent prototype of spec §9)")
    print(f"wrote {', '.join(p.name for p in paths)}, metrics.json and "
          f"{', '.join(scenarios.PAPER)}/timeseries.csv in {out}")
    return 0


def cmd_compare(args) -> int:
    from .compare import command

    return command(args)


COMMANDS = {"list": cmd_list, "run": cmd_run, "reproduce": cmd_reproduce, "compare": cmd_compare}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"sensorless: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
