"""`sensorless sweep` and `sensorless sweep-plot`: parsers and handlers (cli.py registers them)."""

from __future__ import annotations

import sys
from pathlib import Path

# plain numbers, so that building the parser imports neither numpy nor Dask
TIMEOUT_S = 30.0  # = run.TIMEOUT_S
MAX_MEMBERS = 1_000_000  # = study.MAX_MEMBERS


def register(sub) -> dict:
    """Add the two subcommands to cli's subparsers; return {name: handler}."""
    sw = sub.add_parser(
        "sweep", help="run a study: a grid or Monte Carlo over any settings (resumable)",
        description="Run every member of a study (TOML/YAML, or a shipped name; see --list) "
                    "with simulate_batch, on all local cores, a local Dask cluster "
                    "(--workers) or an existing one (--scheduler). Results: one Parquet file "
                    "per finished chunk in OUT/results; rerunning into OUT skips the members "
                    "stored there (same index and scenario hash). One sweep at a time writes "
                    "into OUT. Figures: OUT/plots.")
    sw.add_argument("study", nargs="?", help="a study file (.toml/.yaml) or a shipped study name")
    sw.add_argument("--list", action="store_true", help="list the shipped studies")
    sw.add_argument("--out", default=None, help="output folder (default: ./sweep-out/STUDY)")
    sw.add_argument("--workers", type=int, default=None, metavar="N",
                    help="start a local Dask cluster of N worker processes (127.0.0.1)")
    sw.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="use an existing Dask distributed cluster")
    sw.add_argument("--chunk", type=int, default=None, metavar="N",
                    help="members per chunk (default: a few chunks per worker, at most 256)")
    sw.add_argument("--timeout", type=float, default=TIMEOUT_S, metavar="SECONDS",
                    help="Dask: time allowed for the cluster to start, the connection and the "
                         f"scheduler's first answer (default {TIMEOUT_S:g})")
    sw.add_argument("--max-members", type=int, default=MAX_MEMBERS, metavar="N",
                    help=f"refuse a study of more members (default {MAX_MEMBERS})")
    sw.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a setting of the base scenario (repeatable)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument("--no-plot", action="store_true", help="do not write the figures at the end")
    sw.add_argument("--format", default="png", choices=("png", "pdf", "svg"),
                    help="figure format (default png)")
    sp = sub.add_parser("sweep-plot", help="figures of a stored sweep",
                        description="Write DIR/plots/METRIC.png for each kept metric of a sweep.")
    sp.add_argument("dir", help="the sweep's output folder")
    sp.add_argument("--metric", action="append", default=None, metavar="NAME@WINDOW",
                    help="a stored column, e.g. rms_force_tracking_N@0.5-2.5 (default: "
                         "every kept metric over the whole run)")
    sp.add_argument("--format", default="png", choices=("png", "pdf", "svg"),
                    help="figure format (default png)")
    return {"sweep": cmd_sweep, "sweep-plot": cmd_sweep_plot}


def cmd_sweep(args) -> int:
    from ..errors import ConfigError
    from ..studies import REGISTRY, describe

    if args.list:
        width = max(len(name) for name in REGISTRY)
        for name in REGISTRY:
            print(f"{name:<{width}}  {describe(name)}")
        return 0
    if not args.study:
        raise ConfigError("study", None, "give a study file or a shipped name (see --list)")
    from .run import check_options

    # the options first, then the study (its size before its members), then --out:
    # a mistake in any of them leaves nothing on disk
    check_options(args.workers, args.scheduler, args.chunk, args.timeout)
    from .plot import sweep_plot
    from .run import sweep
    from .store import read
    from .study import load_study
    from .summary import format_summary
    from ..outdir import check_output_dir

    if args.out:
        check_output_dir(args.out)  # a device or a path through a file: before the study
    study = load_study(args.study, args.overrides, max_members=args.max_members)
    out = Path(args.out) if args.out else Path("sweep-out") / study.name
    check_output_dir(out)
    try:
        stats = sweep(study, out, workers=args.workers, scheduler=args.scheduler,
                      chunk=args.chunk, quiet=args.quiet, timeout=args.timeout)
    except KeyboardInterrupt:
        print(f"sensorless: sweep interrupted; finished chunks are kept in {out}/results "
              "(rerun the same command to continue)", file=sys.stderr)
        return 130
    for name, why, moved in stats["damaged"]:
        print(f"sensorless: warning: results/{name} is damaged ({why}); moved to {moved}, "
              "its members were run again", file=sys.stderr)
    frame = read(out, study)
    print(format_summary(frame, study, stats))
    if not args.no_plot:
        paths = sweep_plot(out, fmt=args.format)
        print(f"wrote {out}/results ({len(frame)} members) and {', '.join(str(p) for p in paths)}")
    return 0


def cmd_sweep_plot(args) -> int:
    from .plot import sweep_plot
    from .store import scan

    if (Path(args.dir) / "results").is_dir():
        for chunk, why in scan(args.dir)[1]:
            print(f"sensorless: warning: {chunk} is damaged ({why}); left out of the figures",
                  file=sys.stderr)
    for path in sweep_plot(Path(args.dir), fmt=args.format, metrics=args.metric):
        print(f"wrote {path}")
    return 0
