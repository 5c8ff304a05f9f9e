"""`sensorless compare`: estimators x controllers on one scenario and one ground truth.

A combination is an estimator (a name of `estimators()`: "gpi-k1".."gpi-k3", "oracle",
"momentum", "high-gain") and a controller (a name of `controllers.REGISTRY`). The default
matrix answers "what does each part buy": every estimator with the paper's controller, and
every controller with the paper's observer (GPI k = 2). Each combination is the scenario with
`observer` / `controller` replaced (everything else, including the observer's parameter
model, is the scenario's), run once; a run that diverges is a row saying so, with the time.

Metrics (metrics.comparison_metrics) per combination for t >= STARTUP s (after the observer
start-up) and, if the scenario changes the plant's parameters at t_c, for [t_c, t_c + 1 s).

Outputs: comparison.csv (one row per combination, every figure, both windows),
comparison.md (paste-ready tables), force_tracking.png and force_estimation.png (overlays).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import controllers, observers
from .atomic import write_text
from .errors import ConfigError
from .kinds import with_kind
from .metrics import COMPARISON_FIGURES, comparison_metrics
from .plots import save_figure

STARTUP = 0.5  # s: the observers' start-up transient (spec §9, first window)
CHANGE_WINDOW = 1.0  # s after the parameter change
GPI_ORDERS = (1, 2, 3)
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
    return names


def _reads_truth(name: str) -> bool:
    kind = observers.REGISTRY.get(name)
    return kind is not None and kind.READS_TRUTH


def estimator_label(name: str) -> str:
    kind = observers.REGISTRY.get(name)
    if kind is not None and kind.READS_TRUTH:
        return kind.LABEL
    if name.startswith("gpi-k"):
        return f"GPI k={name[5:]}"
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
        pairs = ([(e, PAPER_CONTROLLER) for e in known_e]
                 + [(PAPER_ESTIMATOR, c) for c in known_c if c != PAPER_CONTROLLER])
    return [Combination(e, c) for e, c in dict.fromkeys(pairs)]


def scenario_for(base, combination: Combination):
    """The base scenario with the combination's observer kind (and order) and controller."""
    settings = dict(estimators()[combination.estimator])
    observer = with_kind(base.observer, settings.pop("kind"), **settings)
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
                 "-" if _reads_truth(row.combination.estimator) else base.observer.model,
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
    ("torque N m<br>RMS / peak", ("rms_torque_Nm", "peak_torque_Nm"), 2),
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
    lines += [f"Observer parameter model of every model-based estimator: `{model}`{meaning}. "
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
    time, one panel for the estimators (with the paper's controller), one for the
    controllers (with GPI k = 2), one for any other pairs."""
    from matplotlib.figure import Figure

    groups = {
        f"estimators, with {PAPER_CONTROLLER}":
            [r for r in rows if r.combination.controller == PAPER_CONTROLLER],
        f"controllers, with {estimator_label(PAPER_ESTIMATOR)}":
            [r for r in rows if r.combination.estimator == PAPER_ESTIMATOR],
    }
    shown = {id(r) for group in groups.values() for r in group}
    groups["other combinations"] = [r for r in rows if id(r) not in shown]
    groups = {k: [r for r in v if r.status != "not run"] for k, v in groups.items()}
    groups = {k: v for k, v in groups.items() if v}
    colours = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442",
               "#000000")
    styles = ("-", "--", "-.", ":")
    out = {}
    for name, attr, ylabel in (("force_tracking.png", "force_tracking", "λ − λ_d [N]"),
                               ("force_estimation.png", "force_estimation", "λ̂ − λ [N]")):
        fig = Figure(figsize=(7.0, 2.6 * max(1, len(groups)) + 0.4), layout="constrained")
        axes = np.atleast_1d(fig.subplots(max(1, len(groups)), 1, sharex=True, squeeze=False)[:, 0])
        for ax, (title, group) in zip(axes, groups.items()):
            span = 0.0
            for i, row in enumerate(group):
                y = getattr(row, attr)
                label = {"estimators": estimator_label(row.combination.estimator),
                         "controllers": row.combination.controller}.get(
                    title.split(",")[0], row.combination.label)
                if row.status == "diverged":
                    label += f" (diverged at {row.diverged_at:.3f} s)"
                ax.plot(row.t, y, color=colours[i % len(colours)], linestyle=styles[i % len(styles)],
                        linewidth=0.9, label=label)
                if row.status == "diverged" and len(row.t):
                    ax.plot(row.t[-1], y[-1], "x", color=colours[i % len(colours)])
                else:
                    after = row.t >= STARTUP
                    if np.any(after):
                        span = max(span, float(np.max(np.abs(y[after]))))
            ax.axvspan(0.0, STARTUP, color="0.9", zorder=0, linewidth=0)
            if span > 0:
                ax.set_ylim(-1.15 * span, 1.15 * span)  # start-up transient clipped (grey band)
            ax.set_title(title, loc="left", fontsize=9)
            ax.set_ylabel(ylabel)
            ax.grid(True, linewidth=0.4, alpha=0.5)
            ax.legend(fontsize=7, ncols=2, loc="upper right")
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"{base.name}: {'force tracking' if attr == 'force_tracking' else 'force estimation'}"
                     f" (observer model '{base.observer.model}'; grey: start-up, y clipped to t ≥ {STARTUP:g} s)",
                     fontsize=9)
        out[name] = fig
    return out


def write_outputs(rows, base, out_dir, total_runtime=None) -> list[Path]:
    """Write comparison.csv, comparison.md and the two overlay figures into `out_dir`."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in (("comparison.csv", csv_text(rows, base)),
                       ("comparison.md", markdown_text(rows, base, total_runtime))):
        paths.append(write_text(out_dir / name, text))
    for name, fig in figures(rows, base).items():
        paths.append(save_figure(fig, out_dir / name))
    return paths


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


def command(args) -> int:
    """`sensorless compare` (args: scenario, estimators, controllers, out, overrides)."""
    from . import scenarios

    base = scenarios.load(args.scenario, args.overrides)
    combinations = matrix(args.estimators, args.controllers)
    out = Path(args.out) if args.out else Path("compare-out") / base.name
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("--out", str(out), f"cannot be written ({exc.strerror or exc})") from None
    start = time.perf_counter()
    rows = run_comparison(base, combinations, progress=_Progress(sys.stderr))
    total = time.perf_counter() - start
    paths = write_outputs(rows, base, out, total)
    print(markdown_text(rows, base, total), end="")
    failed = [r for r in rows if r.status != "complete"]
    for r in failed:
        print(f"sensorless: {r.combination.label}: {r.message}", file=sys.stderr)
    print(f"wrote {', '.join(p.name for p in paths)} in {out}")
    return 0
