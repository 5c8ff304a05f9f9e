"""`sensorless compare`: estimators x controllers on one scenario and one ground truth.

A combination is an estimator (a name of `estimators()`: "gpi-k1".."gpi-k4", "oracle",
"momentum", "high-gain") and a controller (a name of `controllers.REGISTRY`). The default
matrix answers "what does each part buy": every estimator with the paper's controller, and
every controller with the paper's observer (GPI k = 2). Each combination is the scenario with
`observer` / `controller` replaced (everything else, including the observer's parameter
model, is the scenario's), run once; a run that diverges is a row saying so, with the time.

Metrics (metrics.comparison_metrics) per combination for t >= STARTUP s (after the observer
start-up) and, if the scenario changes the plant's parameters at t_c, for [t_c, t_c + 1 s).

Outputs: comparison.csv (one row per combination, every figure, both windows),
comparison.md (paste-ready tables), force_tracking.png and force_estimation.png (overlays),
traces.npz and scenario.toml (what `sensorless plot` needs to redraw the overlays).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from . import controllers, observers
from .atomic import write_text
from .errors import ConfigError
from .kinds import with_kind
from .metrics import COMPARISON_FIGURES, comparison_metrics
from .plots import save_figure

STARTUP = 0.5  # s: the observers' start-up transient (spec §9, first window)
CHANGE_WINDOW = 1.0  # s after the parameter change
GPI_ORDERS = (1, 2, 3, 4)  # every order the GPI observer has (observers.gpi)
DEFAULT_GPI_ORDERS = (1, 2, 3)  # in the default matrix; k = 4 by name (--estimators gpi-k4)
# Settings compare sets per row: an override of one is refused, naming the option to use.
VARIED = {"observer.kind": "--estimators", "observer.order": "--estimators",
          "controller.kind": "--controllers"}
PAPER_ESTIMATOR = "gpi-k2"
PAPER_CONTROLLER = controllers.PAPER


def estimators() -> dict[str, dict]:
    """Estimator name -> the ObserverConfig fields it sets (kind, and order for the GPI)."""
    names = {}
    for kind in observers.REGISTRY:
        if kind == "gpi":
            names.update({f"gpi-k{k}": {"kind": "gpi", "order": k} for k in GPI_ORDERS})
        else:
            names[kind] = {"kind": kind}
    for kind, cls in observers.REGISTRY.items():  # issue 13: + online identification
        if cls.DISTURBANCE_TORQUE:
            base = {"kind": "gpi", "order": 2} if kind == "gpi" else {"kind": kind}
            names[f"identified-{'gpi-k2' if kind == 'gpi' else kind}"] = {**base, "model": "identified"}
    return names


def _observer_model(name, base) -> str:
    """The observer model of estimator `name` on `base` ('-' for ideal sensors)."""
    if _reads_truth(name):
        return "-"
    return estimators().get(name, {}).get("model", base.observer.model)


def _reads_truth(name: str) -> bool:
    kind = observers.REGISTRY.get(name)
    return kind is not None and kind.READS_TRUTH


def estimator_label(name: str) -> str:
    kind = observers.REGISTRY.get(name)
    if kind is not None and kind.READS_TRUTH:
        return kind.LABEL
    if name.startswith("gpi-k"):
        return f"GPI k={name[5:]}"
    if name.startswith("identified-"):
        return f"{estimator_label(name[len('identified-'):])} + identification"
    return name


@dataclass(frozen=True)
class Combination:
    estimator: str
    controller: str

    @property
    def label(self) -> str:
        return f"{estimator_label(self.estimator)} + {self.controller}"


def matrix(estimator_names=None, controller_names=None) -> list[Combination]:
    """The combinations to run.

    Neither given: every estimator with the paper's controller, then every other controller
    with GPI k = 2. Only estimators: each with the paper's controller. Only controllers:
    each with GPI k = 2. Both: every pair. Unknown names raise ConfigError.
    """
    known_e, known_c = list(estimators()), list(controllers.REGISTRY)
    for option, names, known in (("--estimators", estimator_names, known_e),
                                 ("--controllers", controller_names, known_c)):
        for name in names or ():
            if name not in known:
                raise ConfigError(option, name, f"allowed: {', '.join(known)}")
    if estimator_names and controller_names:
        pairs = [(e, c) for e in estimator_names for c in controller_names]
    elif estimator_names:
        pairs = [(e, PAPER_CONTROLLER) for e in estimator_names]
    elif controller_names:
        pairs = [(PAPER_ESTIMATOR, c) for c in controller_names]
    else:
        default_e = [e for e in known_e if not e.startswith("gpi-k")
                     or int(e[5:]) in DEFAULT_GPI_ORDERS]
        pairs = ([(e, PAPER_CONTROLLER) for e in default_e]
                 + [(PAPER_ESTIMATOR, c) for c in known_c if c != PAPER_CONTROLLER])
    return [Combination(e, c) for e, c in dict.fromkeys(pairs)]


def scenario_for(base, combination: Combination):
    """The base scenario with the combination's observer kind (and order) and controller."""
    settings = dict(estimators()[combination.estimator])
    kind = settings.pop("kind")
    fields = observers.REGISTRY[kind].__dataclass_fields__
    if "force_recovery" in fields and kind != base.observer.kind:
        # each kind's own recovery, not the scenario observer's of another kind
        settings["force_recovery"] = fields["force_recovery"].default
    observer = with_kind(base.observer, kind, **settings)
    controller = with_kind(base.controller, combination.controller)
    return dataclasses.replace(base, observer=observer, controller=controller)


def windows(scenario) -> dict[str, tuple[float, float]]:
    """Metric windows: 'after start-up' (t >= STARTUP) and, with a parameter change at t_c
    inside the run, 'after change' [t_c, t_c + CHANGE_WINDOW)."""
    out = {"after_startup": (STARTUP, math.inf)}
    change = scenario.plant.parameter_change.time
    if scenario.plant.parameter_change.happens and change < scenario.duration:
        out["after_change"] = (change, change + CHANGE_WINDOW)
    return out


@dataclass(frozen=True)
class Row:
    """One combination's outcome: metrics per window, status, and the traces to plot."""

    combination: Combination
    status: str  # "complete", "diverged", or "not run"
    message: str  # the Result's status line or the ConfigError
    diverged_at: float | None  # s
    in_contact: bool | None  # lam > 0 at every computed sample
    runtime: float  # s
    metrics: dict  # window name -> comparison_metrics dict
    t: np.ndarray
    force_tracking: np.ndarray  # lam - lam_des, N
    force_estimation: np.ndarray  # lam_hat - lam, N


def run_one(base, combination: Combination, simulate) -> Row:
    """Run one combination; a ConfigError (e.g. an incompatible pair) becomes a 'not run' row."""
    empty = np.zeros(0)
    start = time.perf_counter()
    try:
        scenario = scenario_for(base, combination)
        result = simulate(scenario)
    except ConfigError as exc:
        return Row(combination, "not run", str(exc), None, None, time.perf_counter() - start,
                   {}, empty, empty, empty)
    runtime = time.perf_counter() - start
    metrics = {name: comparison_metrics(result, a, b) for name, (a, b) in windows(scenario).items()}
    diverged_at = None if result.complete else float(result.t[-1])
    return Row(combination, "complete" if result.complete else "diverged", result.status,
               diverged_at, bool(np.all(result.lam > 0)), runtime, metrics, result.t.copy(),
               result.lam - result.lam_des, result.lam_hat - result.lam)


def run_comparison(base, combinations, progress=None) -> list[Row]:
    """Run every combination on `base`; `progress(i, n, combination, row)` is called before
    (row None) and after each run."""
    from .simulate import simulate

    rows = []
    for i, combination in enumerate(combinations):
        if progress:
            progress(i, len(combinations), combination, None)
        rows.append(run_one(base, combination, simulate))
        if progress:
            progress(i + 1, len(combinations), combination, rows[-1])
    return rows


# ---- outputs ---------------------------------------------------------------------------

def csv_text(rows, base) -> str:
    """comparison.csv: one row per combination; figures as '<window>.<figure>' columns."""
    names = list(windows(base))
    keys = [key for key, _, _ in COMPARISON_FIGURES]
    header = (["scenario", "estimator", "controller", "observer_model", "status",
               "diverged_at_s", "in_contact", "runtime_s"]
              + [f"{w}.{k}" for w in names for k in keys])
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        cells = [base.name, row.combination.estimator, row.combination.controller,
                 _observer_model(row.combination.estimator, base),
                 row.status, "" if row.diverged_at is None else f"{row.diverged_at:.4f}",
                 "" if row.in_contact is None else str(row.in_contact).lower(),
                 f"{row.runtime:.3f}"]
        for w in names:
            m = row.metrics.get(w, {})
            cells += [repr(m[k]) if k in m else "" for k in keys]
        writer.writerow(cells)
    return out.getvalue()


# Columns of the markdown tables: (heading, (key, ...) shown as "a / b", decimals).
MD_COLUMNS = (
    ("abs(λ − λ_d) N<br>RMS / max", ("rms_force_tracking_N", "max_abs_force_tracking_N"), 3),
    ("abs(λ̂ − λ) N<br>RMS / max", ("rms_force_estimation_N", "max_abs_force_estimation_N"), 3),
    ("abs(q̇̂ − q̇) rad/s<br>RMS", ("rms_velocity_estimation_rad_s",), 4),
    ("tip error mm<br>RMS / max", ("rms_tip_position_error_mm", "max_tip_position_error_mm"), 3),
    ("abs(ϕ error) deg<br>max", ("max_abs_orientation_error_deg",), 4),
    ("‖τ‖ N m (vector norm)<br>RMS / max", ("rms_torque_Nm", "peak_torque_Nm"), 2),
)


def _md_cells(row, window):
    if row.status == "not run":
        return ["not run"] + ["—"] * len(MD_COLUMNS)
    if row.status == "diverged":
        contact = f"**diverged at {row.diverged_at:.3f} s**"
        return [contact] + ["—"] * len(MD_COLUMNS)
    m = row.metrics[window]
    contact = "yes" if row.in_contact else "**no** (λ ≤ 0)"
    cells = [contact]
    for _, keys, decimals in MD_COLUMNS:
        cells.append(" / ".join(f"{m[k]:.{decimals}f}" for k in keys))
    return cells


def markdown_text(rows, base, total_runtime=None) -> str:
    """comparison.md: one table per metric window, then notes on the combinations."""
    model = base.observer.model
    lines = [f"# Comparison on `{base.name}`", ""]
    if base.description:
        lines += [base.description, ""]
    meaning = {"true": " (the plant's own parameters, following any change: the reading that "
                       "reproduces Fig. 4(c))",
               "nominal": " (the believed starting parameters; a change is not followed)",
               "adaptive": " (the controller's p̂)"}.get(model, "")
    lines += [f"Observer parameter model of every model-based estimator: `{model}`{meaning}"
              " (`+ identification`: the believed model with online identification of its "
              "error, `observer.model = \"identified\"`). "
              "The oracle reads the plant's true velocity and force (ideal sensors).",
              "",
              "Contact: λ > 0 at every sample of the run (the whole run, from t = 0)."]
    for window, (a, b) in windows(base).items():
        span = f"t ≥ {a:g} s" if math.isinf(b) else f"{a:g} s ≤ t < {b:g} s (the second after the parameter change)"
        lines += ["", f"## {span}", ""]
        head = ["estimator", "controller", "contact"] + [h for h, _, _ in MD_COLUMNS]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join(["---"] * 3 + ["---:"] * len(MD_COLUMNS)) + "|")
        for row in rows:
            c = row.combination
            lines.append("| " + " | ".join([estimator_label(c.estimator), c.controller]
                                           + _md_cells(row, window)) + " |")
    if (model == "true" and "after_change" in windows(base)
            and any(r.combination.controller == "gpi-rejection" for r in rows)):
        lines += ["", "Note: with observer model `true`, gpi-rejection's cancellation term after "
                  "the change is the disagreement between the controller's nominal model and the "
                  "observer's (the plant's) one, i.e. plant knowledge a real robot does not have; "
                  "rerun with `--set observer.model=nominal` for the realistic reading."]
    notes = [f"- {r.combination.label}: {r.message}" for r in rows if r.status != "complete"]
    if notes:
        lines += ["", "Runs that did not complete:", ""] + notes
    runtime = sum(r.runtime for r in rows) if total_runtime is None else total_runtime
    lines += ["", f"{len(rows)} combinations, {runtime:.1f} s in all. Torque: the Euclidean "
              "norm of the commanded joint torque vector (RMS and largest value)."]
    return "\n".join(lines) + "\n"


def figures(rows, base) -> dict:
    """{'force_tracking.png': Figure, 'force_estimation.png': Figure}: λ − λ_d and λ̂ − λ over
    time, one row for the estimators (with the paper's controller), one for the
    controllers (with GPI k = 2), one for any other pairs. Each row is a start-up panel
    and a panel for the rest of the run (plots' layout), with the scenario's events (the
    switch of eq. 47, a parameter change) marked; every line has its own colour and style."""
    import matplotlib

    from . import plots

    groups = {
        f"estimators, with {PAPER_CONTROLLER}":
            [r for r in rows if r.combination.controller == PAPER_CONTROLLER],
        f"controllers, with {estimator_label(PAPER_ESTIMATOR)}":
            [r for r in rows if r.combination.estimator == PAPER_ESTIMATOR],
    }
    shown = {id(r) for group in groups.values() for r in group}
    groups["other combinations"] = [r for r in rows if id(r) not in shown]
    groups = {k: [r for r in v if r.status != "not run"] for k, v in groups.items()}
    groups = {k: v for k, v in groups.items() if v} or {"no completed runs": []}
    t_end = max([float(r.t[-1]) for r in rows if len(r.t)] + [STARTUP])
    marks = plots.events(_EventSource(base, t_end))
    out = {}
    for name, attr, ylabel, what in (
            ("force_tracking.png", "force_tracking", r"$\lambda-\lambda_d$ [N]", "force tracking"),
            ("force_estimation.png", "force_estimation", r"$\hat\lambda-\lambda$ [N]",
             "force estimation")):
        with matplotlib.rc_context(plots.STYLE):
            fig, panels = plots._layout([False] * len(groups), t_end, STARTUP,
                                        extra_height=0.8, width=8.0,
                                        heights=(1.6,) * len(groups))
            for panel, (title, group) in zip(panels, groups.items()):
                panel.hline(0.0)
                entries = []
                for i, row in enumerate(group):
                    look = plots.Look(**plots.series_style(i), lw=1.1, zorder=2.0 + 0.01 * i)
                    y = getattr(row, attr)
                    panel.plot(row.t, y, look, STARTUP)
                    label = {"estimators": estimator_label(row.combination.estimator),
                             "controllers": row.combination.controller}.get(
                        title.split(",")[0], row.combination.label)
                    if row.status == "diverged":
                        label += f" (diverged at {row.diverged_at:.3f} s)"
                        ax = panel.main if row.t[-1] >= STARTUP else panel.startup
                        ax.plot(row.t[-1], y[-1], "x", color=look.color)
                    entries.append((look, label))
                panel.startup.set_ylabel(ylabel)
                plots._title(panel, title)
                event_entries = plots._mark_events([panel], marks, STARTUP)
                handles = [Line2D([], [], label=label, **look.kw())
                           for look, label in entries + event_entries]
                panel.main.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5),
                                  fontsize=plots.NOTE_SIZE + 0.5, frameon=False, handlelength=3.0)
            plots._heading(fig, f"{base.name}: {what} (observer model '{base.observer.model}'); "
                                f"left: start-up, 0–{STARTUP:g} s")
        out[name] = fig
    return out


@dataclass(frozen=True)
class _EventSource:
    """What plots.events reads of a run: its scenario and time axis."""

    scenario: object
    t_end: float

    @property
    def t(self):
        return np.array([0.0, self.t_end])


def write_outputs(rows, base, out_dir, total_runtime=None) -> list[Path]:
    """Write comparison.csv, comparison.md and the two overlay figures into `out_dir`."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in (("comparison.csv", csv_text(rows, base)),
                       ("comparison.md", markdown_text(rows, base, total_runtime))):
        paths.append(write_text(out_dir / name, text))
    paths.append(save_traces(rows, base, out_dir))
    for name, fig in figures(rows, base).items():
        paths.append(save_figure(fig, out_dir / name))
    return paths


def save_traces(rows, base, out_dir) -> Path:
    """traces.npz (each row's t, lam - lam_des, lam_hat - lam and what the figures name)
    and scenario.toml (the base scenario), so that `sensorless plot` redraws the overlays."""
    import json

    from .atomic import atomic_write
    from .configio import dumps_scenario

    out_dir = Path(out_dir)
    meta = [{"estimator": r.combination.estimator, "controller": r.combination.controller,
             "status": r.status, "message": r.message, "diverged_at": r.diverged_at}
            for r in rows]
    arrays = {"meta": np.array(json.dumps(meta))}
    for i, r in enumerate(rows):
        arrays.update({f"t{i}": r.t, f"force_tracking{i}": r.force_tracking,
                       f"force_estimation{i}": r.force_estimation})
    with atomic_write(out_dir / "traces.npz") as fh:
        np.savez(fh, **arrays)
    write_text(out_dir / "scenario.toml", dumps_scenario(base))
    return out_dir / "traces.npz"


def load_traces(folder):
    """(rows, base) as saved by save_traces; the rows carry no metrics (figures only)."""
    import json

    from .configio import load_scenario_file

    folder = Path(folder)
    with np.load(folder / "traces.npz") as data:
        meta = json.loads(str(data["meta"]))
        rows = [Row(Combination(m["estimator"], m["controller"]), m["status"], m["message"],
                    m["diverged_at"], None, 0.0, {}, data[f"t{i}"], data[f"force_tracking{i}"],
                    data[f"force_estimation{i}"]) for i, m in enumerate(meta)]
    return rows, load_scenario_file(folder / "scenario.toml")


# ---- command ---------------------------------------------------------------------------

class _Progress:
    """A one-line progress bar on a terminal, one line per run otherwise."""

    def __init__(self, stream, width=24):
        self.stream = stream
        self.width = width
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start = time.perf_counter()

    def __call__(self, i, n, combination, row):
        done = int(self.width * i / n) if n else self.width
        bar = "#" * done + "." * (self.width - done)
        elapsed = time.perf_counter() - self.start
        if row is None:
            text = f"[{bar}] {i}/{n} running {combination.label} ({elapsed:.1f} s)"
        else:
            outcome = row.status if row.status != "diverged" else f"diverged at {row.diverged_at:.3f} s"
            text = f"[{bar}] {i}/{n} {combination.label}: {outcome} in {row.runtime:.2f} s"
        if self.tty:
            self.stream.write("\r\033[K" + text + ("\n" if i == n and row is not None else ""))
        elif row is not None:
            self.stream.write(text + "\n")
        self.stream.flush()


def refuse_varied(overrides) -> None:
    """ConfigError for an override of a setting compare sets per row (VARIED), also when
    given inside a table (--set 'observer={kind="momentum"}')."""
    from .configio import parse_override

    for text in overrides:
        keys, value = parse_override(text)
        flat = {".".join(keys): value}
        while any(isinstance(v, dict) for v in flat.values()):
            flat = {(f"{k}.{sub}" if isinstance(v, dict) else k): (v[sub] if isinstance(v, dict) else v)
                    for k, v in flat.items() for sub in (v if isinstance(v, dict) else (None,))}
        for key, item in flat.items():
            if key in VARIED:
                option = VARIED[key]
                example = ("--estimators gpi-k4 momentum" if option == "--estimators"
                           else "--controllers adaptive-hybrid pd-pi")
                raise ConfigError(key, item, f"compare sets {key} itself for every row; choose "
                                  f"what to compare with {option} instead (e.g. {example})")


def validate(base, combinations) -> None:
    """Resolve every combination before anything runs: a mistake (a bad override, a bad
    setting of one of the compared kinds) is a ConfigError naming the combination; only an
    incompatible pair (IncompatibleError) is left to become a "not run" row."""
    from .errors import IncompatibleError
    from .simulate import prepare

    if not base.duration > STARTUP:
        raise ConfigError("duration", base.duration, f"allowed: more than {STARTUP:g} s for compare "
                          f"(its metrics start after the observers' start-up, t >= {STARTUP:g} s)")
    shared = {}
    for combination in combinations:
        try:
            prepare(scenario_for(base, combination), shared=shared)
        except IncompatibleError:
            continue
        except ConfigError as exc:
            raise ConfigError(exc.field, exc.value,
                              f"{exc.allowed} (in the combination {combination.label})") from None


def command(args) -> int:
    """`sensorless compare` (args: scenario, estimators, controllers, out, overrides)."""
    from . import scenarios
    from .errors import printable
    from .outdir import check_location, output_folder

    refuse_varied(args.overrides)
    base = scenarios.load(args.scenario, args.overrides)
    combinations = matrix(args.estimators, args.controllers)
    out = Path(args.out) if args.out else Path("compare-out") / base.name
    check_location(out)
    validate(base, combinations)
    from .cli import announce_compilation, jsonable

    quiet, as_json = getattr(args, "quiet", False), getattr(args, "json", False)
    announce_compilation(args)
    start = time.perf_counter()
    with output_folder(out) as tmp:  # the folder appears (or is replaced) whole, at the end
        rows = run_comparison(base, combinations,
                              progress=None if quiet else _Progress(sys.stderr))
        total = time.perf_counter() - start
        paths = write_outputs(rows, base, tmp, total)
    if not (quiet or as_json):
        for line in markdown_text(rows, base, total).splitlines():  # the description is the user's
            print(printable(line))
    failed = [r for r in rows if r.status != "complete"]
    for r in failed:
        print(f"sensorless: {r.combination.label}: {r.message}", file=sys.stderr)
    if as_json:
        print(json.dumps(jsonable({"command": "compare", "scenario": base.name, "out": str(out),
                                   "runtime_s": total, "rows": [row_summary(r) for r in rows]}),
                         indent=2))
    elif not quiet:
        print(f"wrote {', '.join(p.name for p in paths)} in {printable(out)}")
    return 0


def row_summary(row) -> dict:
    """One combination's outcome as plain values (for --json)."""
    return {"estimator": row.combination.estimator, "controller": row.combination.controller,
            "status": row.status, "message": row.message, "diverged_at_s": row.diverged_at,
            "in_contact": row.in_contact, "runtime_s": row.runtime, "metrics": row.metrics}
