"""`sensorless compare`: estimators x controllers on one scenario and one ground truth.

A combination is an estimator (a name of `ESTIMATORS`: "gpi-k1".."gpi-k4", "oracle",
"momentum", "high-gain", and the tuned presets "NAME@tuned") and a controller (a name of
`CONTROLLERS`: every registered controller kind and its "@tuned" presets). Both are
registries of rows (`add_estimator`, `add_controller`): a new observer or controller kind
is a row by registering it, and a named preset is a row by adding it. The default matrix
answers "what does each part buy": every estimator with the paper's controller, and every
controller with the paper's observer (GPI k = 2).

Every combination runs under every sensing condition (`SENSING`: "ideal", the scenario
with its [sensing] section off; "paper-realistic", with paper-realistic's quantised, noisy,
delayed encoders; "scenario", as the scenario gives it) and with one force recovery for
every row (`observer.force_recovery` of every estimator that has one, default "eq25", the
paper's; "own" keeps each kind's own; several recoveries give one set of rows each). Each
run is the scenario with `observer`, `controller` (and `sensing`) replaced, everything
else, including the observer's parameter model, the scenario's; a run that diverges is a
row saying so, with the time.

Metrics (metrics.comparison_metrics, plus the signed mean of lam_hat - lam and the torque
chattering) per run for t >= STARTUP s (after the observer start-up) and, if the scenario
changes the plant's parameters at t_c, for [t_c, t_c + 1 s) and for t >= t_c + SETTLED s.

Outputs: comparison.csv (one row per run, every figure, every window, and the full
observer and controller settings of the row), comparison.md (paste-ready tables),
force_tracking.png and force_estimation.png (overlays), traces.npz and scenario.toml (what
`sensorless plot` needs to redraw the overlays).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from . import controllers, observers
from .atomic import write_text
from .errors import ConfigError
from .kinds import with_kind
from .metrics import COMPARISON_FIGURES, constraint_sums, comparison_metrics
from .plots import save_figure

STARTUP = 0.5  # s: the observers' start-up transient (spec §9, first window)
CHANGE_WINDOW = 1.0  # s after the parameter change
SETTLED = 1.5  # s after the parameter change: the 'settled' window starts there (t >= 4 s in Fig. 4)
CHATTER_HZ = 50.0  # torque chattering: the commanded torque's part above this frequency
GPI_ORDERS = (1, 2, 3, 4)  # every order the GPI observer has (observers.gpi)
DEFAULT_GPI_ORDERS = (1, 2, 3)  # in the default matrix; k = 4 by name (--estimators gpi-k4)
# Settings compare sets per row: an override of one is refused, naming the option to use.
VARIED = {"observer.kind": "--estimators", "observer.order": "--estimators",
          "controller.kind": "--controllers", "observer.force_recovery": "--recovery"}
PAPER_ESTIMATOR = "gpi-k2"
PAPER_CONTROLLER = controllers.PAPER
OWN = "own"  # --recovery own: each estimator keeps its kind's own recovery
DEFAULT_RECOVERY = "eq25"  # one recovery for every row: the paper's eq. 25
TUNED = "@tuned"  # suffix of the presets of sensorless/tuning/presets.json


# ---- the rows: registries of estimators and controllers --------------------------------

@dataclass(frozen=True)
class Entry:
    """One estimator or controller of compare: the config fields it sets (kind first; the
    rest of the section is the scenario's), its label, and whether the default matrix has it."""

    name: str
    settings: dict
    label: str
    default: bool = True
    note: str = ""  # where the settings come from (a preset's search)


ESTIMATORS: dict[str, Entry] = {}
CONTROLLERS: dict[str, Entry] = {}


def add_estimator(name, settings, label=None, *, default=True, note=""):
    """Register an estimator row: `settings` are ObserverConfig fields, `kind` required."""
    ESTIMATORS[name] = Entry(name, dict(settings), label or name, default, note)


def add_controller(name, settings, label=None, *, default=True, note=""):
    """Register a controller row: `settings` are ControllerConfig fields, `kind` required."""
    CONTROLLERS[name] = Entry(name, dict(settings), label or name, default, note)


def _register_kinds():
    """A row per registered kind (GPI: one per order); kinds registered later (imported
    after compare) are added when the registries are read."""
    for kind, cls in observers.REGISTRY.items():
        if kind == "gpi":
            for k in GPI_ORDERS:
                if f"gpi-k{k}" not in ESTIMATORS:
                    add_estimator(f"gpi-k{k}", {"kind": "gpi", "order": k}, f"GPI k={k}",
                                  default=k in DEFAULT_GPI_ORDERS)
        elif kind not in ESTIMATORS:
            add_estimator(kind, {"kind": kind}, cls.LABEL if cls.READS_TRUTH else kind)
    for kind, cls in observers.REGISTRY.items():  # issue 13: + online identification
        if cls.DISTURBANCE_TORQUE:
            base = "gpi-k2" if kind == "gpi" else kind
            name = f"identified-{base}"
            if name not in ESTIMATORS:
                add_estimator(name, {**ESTIMATORS[base].settings, "model": "identified"},
                              f"{ESTIMATORS[base].label} + identification")
    for kind in controllers.task_free():  # a kind with its own task runs only its scenarios
        if kind not in CONTROLLERS:
            add_controller(kind, {"kind": kind})


def _register_presets():
    """The '@tuned' rows of sensorless/tuning/presets.json (python -m sensorless.tuning)."""
    from .tuning import load_presets

    presets = load_presets()
    note = presets.get("note", "")
    for name, entry in presets.get("estimators", {}).items():
        settings = {k: v for k, v in _as_config(entry["settings"]).items() if k != "force_recovery"}
        add_estimator(name + TUNED, settings, f"{_label(name)} (tuned)", note=note)
    for name, entry in presets.get("controllers", {}).items():
        add_controller(name + TUNED, _as_config(entry["settings"]), f"{name} (tuned)", note=note)


def _label(name):
    entry = ESTIMATORS.get(name)
    return entry.label if entry else name


def _as_config(settings):
    """JSON lists as the tuples the frozen config classes hold."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}


def _rows(registry):
    _register_kinds()
    if not any(name.endswith(TUNED) for name in registry):
        _register_presets()
    return registry


def estimators() -> dict[str, dict]:
    """Estimator name -> the ObserverConfig fields it sets (kind, and order for the GPI)."""
    return {name: dict(e.settings) for name, e in _rows(ESTIMATORS).items()}


def controller_rows() -> dict[str, dict]:
    """Controller name -> the ControllerConfig fields it sets (kind, and a preset's gains)."""
    return {name: dict(e.settings) for name, e in _rows(CONTROLLERS).items()}


def _observer_model(name, base) -> str:
    """The observer model of estimator `name` on `base` ('-' for ideal sensors)."""
    if _reads_truth(name):
        return "-"
    return estimators().get(name, {}).get("model", base.observer.model)


def _reads_truth(name: str) -> bool:
    entry = _rows(ESTIMATORS).get(name)
    kind = observers.REGISTRY.get(entry.settings["kind"]) if entry else None
    return kind is not None and kind.READS_TRUTH


def estimator_label(name: str) -> str:
    entry = _rows(ESTIMATORS).get(name)
    return entry.label if entry else name


# ---- sensing conditions and recoveries -------------------------------------------------

def _per_joint(values, n):
    """A per-joint tuple of paper-realistic's (3 joints) for an n-joint arm: the same value
    on every joint where paper-realistic has one value on all."""
    values = tuple(float(v) for v in values)
    if len(values) == n:
        return values
    if len(set(values)) == 1:
        return values[:1] * n
    raise ConfigError("--sensing", "paper-realistic",
                      f"its per-joint values {list(values)} do not fit a {n}-joint arm")


def sensing_for(base, condition):
    """The base scenario's [sensing] under `condition` (a key of SENSING)."""
    from . import scenarios
    from .sensing import SensingConfig

    if condition == "scenario":
        return base.sensing
    if condition == "ideal":
        return SensingConfig()
    if condition != "paper-realistic":
        raise ConfigError("--sensing", condition, f"allowed: {', '.join(SENSING)}")
    from .robots import get_robot

    realistic = scenarios.load("paper-realistic").sensing
    n = get_robot(base.robot).n
    return dataclasses.replace(realistic, counts_per_rev=_per_joint(realistic.counts_per_rev, n),
                               noise_std_deg=_per_joint(realistic.noise_std_deg, n))


SENSING = {
    "ideal": "no quantisation, noise or delay (the scenario's [sensing] switched off)",
    "paper-realistic": "paper-realistic's encoders: 400,000 counts/rev, 0.001° noise, "
                       "1-period delay (seed 7); nothing else of paper-realistic",
    "scenario": "the scenario's own [sensing] section, with any --set sensing.*",
}
DEFAULT_SENSING = ("ideal", "paper-realistic")


def recoveries() -> list[str]:
    from .force_recovery import RECOVERIES
    return [*RECOVERIES, OWN]


def sensing_description(condition) -> str:
    """One line saying what a sensing condition is, with paper-realistic's values read from
    its file."""
    if condition != "paper-realistic":
        return SENSING.get(condition, condition)
    from . import scenarios

    s = scenarios.load("paper-realistic").sensing
    return (f"paper-realistic's encoders: {s.counts_per_rev[0]:,.0f} counts/rev, "
            f"{s.noise_std_deg[0]:g}° noise, {s.delay_periods}-period delay (seed {s.seed}); "
            "nothing else of paper-realistic")


@dataclass(frozen=True)
class Combination:
    """An estimator and a controller, and the sensing condition and force recovery they
    run under (None: as the scenario gives / each kind's own)."""

    estimator: str
    controller: str
    sensing: str | None = None
    recovery: str | None = None

    @property
    def label(self) -> str:
        extra = [x for x in (self.sensing, None if self.recovery in (None, OWN) else
                             f"recovery {self.recovery}") if x]
        more = f" [{', '.join(extra)}]" if extra else ""
        return f"{estimator_label(self.estimator)} + {self.controller}{more}"

    @property
    def pair(self) -> tuple:
        return (self.estimator, self.controller)


def matrix(estimator_names=None, controller_names=None) -> list[Combination]:
    """The estimator x controller pairs to run.

    Neither given: every default estimator with the paper's controller, then every other
    default controller with GPI k = 2. Only estimators: each with the paper's controller.
    Only controllers: each with GPI k = 2. Both: every pair. Unknown names raise ConfigError.
    """
    known_e, known_c = _rows(ESTIMATORS), _rows(CONTROLLERS)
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
        pairs = ([(e, PAPER_CONTROLLER) for e, entry in known_e.items() if entry.default]
                 + [(PAPER_ESTIMATOR, c) for c, entry in known_c.items()
                    if entry.default and c != PAPER_CONTROLLER])
    return [Combination(e, c) for e, c in dict.fromkeys(pairs)]


def plan(combinations, sensing=DEFAULT_SENSING, recovery=(DEFAULT_RECOVERY,)) -> list[Combination]:
    """Every combination under every sensing condition and force recovery, in that order
    (condition, then recovery, then the matrix's order)."""
    for option, names, known in (("--sensing", sensing, list(SENSING)),
                                 ("--recovery", recovery, recoveries())):
        for name in names:
            if name not in known:
                raise ConfigError(option, name, f"allowed: {', '.join(known)}")
    return [dataclasses.replace(c, sensing=s, recovery=r)
            for s in dict.fromkeys(sensing) for r in dict.fromkeys(recovery) for c in combinations]


def scenario_for(base, combination: Combination):
    """The base scenario with the combination's observer (kind, order, a preset's gains and
    the recovery) and controller, under its sensing condition."""
    settings = dict(_rows(ESTIMATORS)[combination.estimator].settings)
    kind = settings.pop("kind")
    fields = observers.REGISTRY[kind].__dataclass_fields__
    if "force_recovery" in fields:  # the oracle reconstructs nothing
        # 'own' (or None): the kind's own default, never the scenario observer's of another kind
        settings.setdefault("force_recovery", fields["force_recovery"].default
                            if combination.recovery in (None, OWN) else combination.recovery)
        if combination.recovery not in (None, OWN):
            settings["force_recovery"] = combination.recovery
    observer = with_kind(base.observer, kind, **settings)
    c_settings = dict(_rows(CONTROLLERS)[combination.controller].settings)
    controller = with_kind(base.controller, c_settings.pop("kind"), **c_settings)
    changes = {"observer": observer, "controller": controller}
    if combination.sensing is not None:
        changes["sensing"] = sensing_for(base, combination.sensing)
    return dataclasses.replace(base, **changes)


def windows(scenario) -> dict[str, tuple[float, float]]:
    """Metric windows: 'after start-up' (t >= STARTUP) and, with a parameter change at t_c
    inside the run, 'after change' [t_c, t_c + CHANGE_WINDOW) and 'settled'
    (t >= t_c + SETTLED, if that is inside the run)."""
    out = {"after_startup": (STARTUP, math.inf)}
    change = scenario.plant.parameter_change.time
    if scenario.plant.parameter_change.happens and change < scenario.duration:
        out["after_change"] = (change, change + CHANGE_WINDOW)
        if change + SETTLED < scenario.duration:
            out["settled"] = (change + SETTLED, math.inf)
    return out


WINDOW_TITLES = {
    "after_startup": "t ≥ {a:g} s",
    "after_change": "{a:g} s ≤ t < {b:g} s (the second after the parameter change)",
    "settled": "t ≥ {a:g} s (settled after the parameter change)",
}

# Figures compare adds to metrics.comparison_metrics (key, heading, unit).
EXTRA_FIGURES = (
    ("mean_force_estimation_N", "mean lam_hat - lam (signed: the bias)", "N"),
    ("chattering_Nm", f"RMS ||tau above {CHATTER_HZ:g} Hz||", "N m"),
)
FIGURES = tuple(COMPARISON_FIGURES) + EXTRA_FIGURES

# What a figure is on an arm in 3-D (the tool point's error over (x, y, z), the orientation
# error the rotation angle of R_d^T R, not a planar phi_tool) and with m > 1 constraints
# (the force figures over all of them: metrics.DEFINITIONS): key -> heading
SPATIAL_HEADINGS = {
    "rms_tip_position_error_mm": "RMS tip error (x, y, z)",
    "max_tip_position_error_mm": "max tip error (x, y, z)",
    "max_abs_orientation_error_deg": "max orientation error (angle of R_d^T R)",
}
MULTI_CONSTRAINT_HEADINGS = {
    "rms_force_tracking_N": "RMS ||lam - lam_des|| (all constraints)",
    "max_abs_force_tracking_N": "max |lam - lam_des| (any constraint)",
    "rms_force_estimation_N": "RMS ||lam_hat - lam|| (all constraints)",
    "max_abs_force_estimation_N": "max |lam_hat - lam| (any constraint)",
    "mean_force_estimation_N": "mean sum(lam_hat - lam) over the constraints",
    "min_lam_N": "min lam (any constraint)",
}


def figure_headings(scenario, figures=FIGURES) -> tuple:
    """`figures` ((key, heading, unit), ...) with the headings they have on `scenario`'s
    surface: SPATIAL_HEADINGS on an arm in 3-D, MULTI_CONSTRAINT_HEADINGS with m > 1."""
    surface = scenario.surface.build()
    headings = dict(SPATIAL_HEADINGS) if getattr(surface, "spatial", False) else {}
    if getattr(surface, "constraints", 1) > 1:
        headings.update(MULTI_CONSTRAINT_HEADINGS)
    return tuple((key, headings.get(key, heading), unit) for key, heading, unit in figures)


def chattering(result, start, end=math.inf, cutoff_hz=CHATTER_HZ) -> float:
    """RMS over start <= t < end of the Euclidean norm of the commanded torque's part above
    cutoff_hz (zero-phase 2nd-order Butterworth high-pass over the whole run), N m; NaN for
    a run too short to filter."""
    from scipy import signal

    tau = np.asarray(result.tau, float)
    t = np.asarray(result.t)
    period = float(t[1] - t[0]) if len(t) > 1 else 0.0
    if len(t) < 16 or not period > 0 or cutoff_hz >= 0.5 / period:
        return math.nan
    sos = signal.butter(2, cutoff_hz, "highpass", fs=1.0 / period, output="sos")
    high = signal.sosfiltfilt(sos, tau, axis=0)
    m = (t >= start) & (t < end)
    return float(np.sqrt(np.mean(np.sum(high[m] ** 2, axis=1)))) if np.any(m) else math.nan


def row_metrics(result, start, end=math.inf) -> dict:
    """comparison_metrics plus the signed mean of lam_hat - lam and the torque chattering."""
    m = comparison_metrics(result, start, end)
    if m["samples"]:
        t = np.asarray(result.t)
        mask = (t >= start) & (t < end)
        m["mean_force_estimation_N"] = float(np.mean(constraint_sums((result.lam_hat - result.lam)[mask])))
        m["chattering_Nm"] = chattering(result, start, end)
    return m


@dataclass(frozen=True)
class Row:
    """One run's outcome: metrics per window, status, the traces to plot, and the full
    settings of its observer and controller."""

    combination: Combination
    status: str  # "complete", "diverged", or "not run"
    message: str  # the Result's status line or the ConfigError
    diverged_at: float | None  # s
    in_contact: bool | None  # lam > 0 at every computed sample
    runtime: float  # s
    metrics: dict  # window name -> row_metrics dict
    t: np.ndarray
    force_tracking: np.ndarray  # lam - lam_des, N
    force_estimation: np.ndarray  # lam_hat - lam, N
    observer_settings: dict = field(default_factory=dict)
    controller_settings: dict = field(default_factory=dict)


def _settings(config) -> dict:
    """Every field of a config dataclass, plain values (tuples as lists)."""
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):  # a sub-table, e.g. [observer.identification]
            value = _settings(value)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def run_one(base, combination: Combination, simulate) -> Row:
    """Run one combination; a ConfigError (e.g. an incompatible pair) becomes a 'not run' row.
    simulate is called as simulate(scenario, check=False): a diverging combination is a row."""
    empty = np.zeros(0)
    start = time.perf_counter()
    settings = ({}, {})
    try:
        scenario = scenario_for(base, combination)
        settings = (_settings(scenario.observer), _settings(scenario.controller))
        result = simulate(scenario, check=False)  # a diverging combination is a row
    except ConfigError as exc:
        return Row(combination, "not run", str(exc), None, None, time.perf_counter() - start,
                   {}, empty, empty, empty, *settings)
    runtime = time.perf_counter() - start
    metrics = {name: row_metrics(result, a, b) for name, (a, b) in windows(scenario).items()}
    diverged_at = None if result.complete else float(result.t[-1])
    return Row(combination, "complete" if result.complete else "diverged", result.status,
               diverged_at, bool(np.all(result.lam > 0)), runtime, metrics, result.t.copy(),
               result.lam - result.lam_des, result.lam_hat - result.lam, *settings)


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

def _conditions(rows):
    """The (sensing, recovery) pairs of the rows, in order."""
    return list(dict.fromkeys((r.combination.sensing, r.combination.recovery) for r in rows))


def _recovery_of(row) -> str:
    """The recovery the row's estimator used ('-' for the oracle, which has none)."""
    return str(row.observer_settings.get("force_recovery", "-")) if row.observer_settings else (
        row.combination.recovery or "")


def csv_text(rows, base) -> str:
    """comparison.csv: one row per run; figures as '<window>.<figure>' columns; the full
    observer and controller settings as JSON."""
    names = list(windows(base))
    keys = [key for key, _, _ in FIGURES]
    header = (["scenario", "estimator", "controller", "observer_model", "status",
               "diverged_at_s", "in_contact", "runtime_s", "sensing", "force_recovery"]
              + [f"{w}.{k}" for w in names for k in keys]
              + ["observer_settings", "controller_settings"])
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        c = row.combination
        cells = [base.name, c.estimator, c.controller,
                 _observer_model(c.estimator, base),
                 row.status, "" if row.diverged_at is None else f"{row.diverged_at:.4f}",
                 "" if row.in_contact is None else str(row.in_contact).lower(),
                 f"{row.runtime:.3f}", c.sensing or "scenario", _recovery_of(row)]
        for w in names:
            m = row.metrics.get(w, {})
            cells += [repr(m[k]) if k in m else "" for k in keys]
        cells += [json.dumps(row.observer_settings, sort_keys=False),
                  json.dumps(row.controller_settings, sort_keys=False)]
        writer.writerow(cells)
    return out.getvalue()


# Columns of the markdown tables: (heading, (key, ...) shown as "a / b", decimals).
MD_COLUMNS = (
    ("abs(λ − λ_d) N<br>RMS / max", ("rms_force_tracking_N", "max_abs_force_tracking_N"), 3),
    ("abs(λ̂ − λ) N<br>RMS / max", ("rms_force_estimation_N", "max_abs_force_estimation_N"), 3),
    ("λ̂ − λ N<br>mean", ("mean_force_estimation_N",), 3),
    ("abs(q̇̂ − q̇) rad/s<br>RMS", ("rms_velocity_estimation_rad_s",), 4),
    ("tip error mm<br>RMS / max", ("rms_tip_position_error_mm", "max_tip_position_error_mm"), 3),
    ("abs(ϕ error) deg<br>max", ("max_abs_orientation_error_deg",), 4),
    ("‖τ‖ N m (vector norm)<br>RMS / max", ("rms_torque_Nm", "peak_torque_Nm"), 2),
    (f"chattering N m<br>RMS ‖τ > {CHATTER_HZ:g} Hz‖", ("chattering_Nm",), 4),
)

# An arm in 3-D: its orientation error is the rotation angle of R_d^T R
SPATIAL_MD_HEADINGS = {("max_abs_orientation_error_deg",): "orientation error deg<br>max"}


def _md_cells(row, window):
    if row.status == "not run":
        return ["not run"] + ["—"] * len(MD_COLUMNS)
    if row.status == "diverged":
        contact = f"**diverged at {row.diverged_at:.3f} s**"
        return [contact] + ["—"] * len(MD_COLUMNS)
    m = row.metrics[window]
    if not m.get("samples"):
        return ["—"] * (len(MD_COLUMNS) + 1)
    contact = "yes" if row.in_contact else "**no** (λ ≤ 0)"
    cells = [contact]
    for _, keys, decimals in MD_COLUMNS:
        cells.append(" / ".join(f"{m[k]:.{decimals}f}" for k in keys))
    return cells


def window_title(name, a, b) -> str:
    return WINDOW_TITLES.get(name, name + " {a:g}–{b:g} s").format(a=a, b=b)


def condition_title(sensing, recovery) -> str:
    rec = {None: "each estimator's own force recovery", OWN: "each estimator's own force recovery"}.get(
        recovery, f"force recovery `{recovery}` for every estimator (the oracle reads the true force)")
    return f"{sensing or 'scenario'} sensing, {rec}"


def markdown_text(rows, base, total_runtime=None) -> str:
    """comparison.md: per sensing condition and recovery, one table per metric window, then
    notes on the combinations."""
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
              "Contact: λ > 0 at every sample of the run (the whole run, from t = 0). "
              "Tip error: the Euclidean distance of the tool point from its desired position. "
              f"Chattering: RMS of the Euclidean norm of the commanded torque's part above "
              f"{CHATTER_HZ:g} Hz (zero-phase 2nd-order Butterworth high-pass)."]
    spatial = getattr(base.surface.build(), "spatial", False)
    if spatial:
        m = getattr(base.surface.build(), "constraints", 1)
        lines += ["", "Arm in 3-D: the tip error is over (x, y, z) and the orientation error "
                  "is the rotation angle of R_dᵀR (the tool frame against its desired one)."
                  + (f" m = {m} constraints: the force figures are the RMS of the Euclidean "
                     "norm of the per-constraint error vector and the largest error of any "
                     "constraint; the mean is of the sum over the constraints; the figures "
                     "draw each constraint." if m > 1 else "")]
    sensing_used = list(dict.fromkeys(r.combination.sensing for r in rows))
    if any(s is not None for s in sensing_used):
        lines += ["", "Sensing conditions: " + "; ".join(
            f"**{s}**: {sensing_description(s)}" for s in sensing_used if s is not None) + "."]
    presets = [e for e in {r.combination.estimator: None for r in rows}] + \
        [c for c in {r.combination.controller: None for r in rows}]
    if any(p.endswith(TUNED) for p in presets):
        from .tuning import load_presets
        lines += ["", "`@tuned` rows: " + load_presets().get("note", "")]
    for sensing, recovery in _conditions(rows):
        group = [r for r in rows if (r.combination.sensing, r.combination.recovery) == (sensing, recovery)]
        lines += ["", f"## {condition_title(sensing, recovery)}"]
        for window, (a, b) in windows(base).items():
            lines += ["", f"### {window_title(window, a, b)}", ""]
            head = ["estimator", "controller", "contact"] + [
                SPATIAL_MD_HEADINGS.get(keys, h) if spatial else h for h, keys, _ in MD_COLUMNS]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "|".join(["---"] * 3 + ["---:"] * len(MD_COLUMNS)) + "|")
            for row in group:
                c = row.combination
                lines.append("| " + " | ".join([estimator_label(c.estimator), c.controller]
                                               + _md_cells(row, window)) + " |")
    if (model == "true" and "after_change" in windows(base)
            and any(r.combination.controller.startswith("gpi-rejection") for r in rows)):
        lines += ["", "Note: with observer model `true`, gpi-rejection's cancellation term after "
                  "the change is the disagreement between the controller's nominal model and the "
                  "observer's (the plant's) one, i.e. plant knowledge a real robot does not have; "
                  "rerun with `--set observer.model=nominal` for the realistic reading."]
    notes = [f"- {r.combination.label}: {r.message}" for r in rows if r.status != "complete"]
    if notes:
        lines += ["", "Runs that did not complete:", ""] + notes
    runtime = sum(r.runtime for r in rows) if total_runtime is None else total_runtime
    lines += ["", f"{len(rows)} runs, {runtime:.1f} s in all. Torque: the Euclidean "
              "norm of the commanded joint torque vector (RMS and largest value). Every row's "
              "full observer and controller settings are in comparison.csv."]
    return "\n".join(lines) + "\n"


def figures(rows, base) -> dict:
    """{'force_tracking.png': Figure, 'force_estimation.png': Figure}: λ − λ_d and λ̂ − λ over
    time, one row for the estimators (with the paper's controller), one for the
    controllers (with GPI k = 2), one for any other pairs. Each row is a start-up panel
    and a panel for the rest of the run (plots' layout), with the scenario's events (the
    switch of eq. 47, a parameter change) marked; every line has its own colour and style."""
    import matplotlib

    from . import plots

    conditions = _conditions(rows)
    groups = {}
    for sensing, recovery in conditions:
        these = [r for r in rows if (r.combination.sensing, r.combination.recovery) == (sensing, recovery)]
        suffix = ""
        if len(conditions) > 1 or sensing is not None:
            rec = f", recovery {recovery}" if recovery not in (None, OWN) else ""
            suffix = f" ({sensing or 'scenario'} sensing{rec})"
        group = {
            f"estimators, with {PAPER_CONTROLLER}{suffix}":
                [r for r in these if r.combination.controller == PAPER_CONTROLLER],
            f"controllers, with {estimator_label(PAPER_ESTIMATOR)}{suffix}":
                [r for r in these if r.combination.estimator == PAPER_ESTIMATOR],
        }
        shown = {id(r) for g in group.values() for r in g}
        group[f"other combinations{suffix}"] = [r for r in these if id(r) not in shown]
        groups.update(group)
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
                ys = [np.reshape(getattr(row, attr), (len(row.t), -1)) for row in group]
                noisy = [_is_noisy(row.t, y) for row, y in zip(group, ys)]
                # what is drawn sets the scale: a noisy series' mean (its band may reach
                # beyond the axis, translucent)
                drawn_ys = [_blocks(row.t, y)[2] if noisy_i else y
                            for row, y, noisy_i in zip(group, ys, noisy)]
                drawn_ts = [_blocks(row.t, y)[0] if noisy_i else row.t
                            for row, y, noisy_i in zip(group, ys, noisy)]
                limits = {part: _robust_limits([_extent(t_i, y_i, part) for t_i, y_i in
                                                zip(drawn_ts, drawn_ys)])
                          for part in ("startup", "main")}
                # the widest series underneath, the narrowest on top
                order = np.argsort([-_extent(row.t, y, "main")[2] for row, y in zip(group, ys)],
                                   kind="stable")
                rank = {int(i): r for r, i in enumerate(order)}
                for i, row in enumerate(group):
                    look = plots.Look(**plots.series_style(i), lw=1.1,
                                      zorder=2.0 + 0.01 * rank[i])
                    label = {"estimators": estimator_label(row.combination.estimator),
                             "controllers": row.combination.controller}.get(
                        title.split(",")[0], row.combination.label)
                    if row.status == "diverged":
                        label += f" (diverged at {row.diverged_at:.3f} s)"
                    off = [i in limits[part][1] for part in ("startup", "main")]
                    parts = [p for p, o in zip(("startup", "main"), off) if o] or ["main"]
                    peak = _num3(max(_extent(row.t, ys[i], p)[3] for p in parts))
                    if noisy[i]:
                        label += (f" ({BLOCK_S * 1e3:g} ms mean" + ("" if any(off) else
                                                                    " and range")
                                  + f"; up to {peak} N" + ("; off the scale)" if any(off)
                                                           else ")"))
                    elif any(off):
                        label += f" (off the scale: up to {peak} N)"
                    # m > 1 constraints: one line per constraint, the r-th dotted after the
                    # first (the run's colour), each named in the legend
                    y_all = ys[i]
                    for r in range(y_all.shape[1]):
                        y = y_all[:, r]
                        look_r = look if r == 0 else plots.Look(look.color, (0, (1, 1.5 * r)),
                                                                look.lw, look.zorder)
                        if noisy[i]:
                            _draw_band(panel, row.t, y, look_r, shade=not any(off))
                        else:
                            panel.plot(row.t, y, look_r, STARTUP)
                        if row.status == "diverged":
                            ax = panel.main if row.t[-1] >= STARTUP else panel.startup
                            ax.plot(row.t[-1], y[-1], "x", color=look.color)
                        entries.append((look_r, label if y_all.shape[1] == 1
                                        else f"{label}, constraint {r + 1}"))
                for part, ax in (("startup", panel.startup), ("main", panel.main)):
                    if limits[part][0] is not None and (limits[part][1] or any(noisy)):
                        ax.set_ylim(*limits[part][0])  # else matplotlib's own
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


# Overlays that no single method hides. A noisy series (sensor noise through a high-gain
# observer, a sliding-mode controller's chattering: a typical sample-to-sample step of
# more than NOISY_STEP of its range) is drawn as its mean and its min-max range over
# BLOCK_S blocks (a translucent band under every line, its peak named in the legend)
# instead of 10^4 segments that paint a solid block. The axis spans what is drawn (a
# noisy series' mean, not its band); a drawn series whose 99th percentile of |y| exceeds
# OFF_SCALE times the median of the others' is left off the axis and named so, so that
# no single one flattens the rest.
NOISY_STEP = 0.02
BLOCK_S = 0.05
OFF_SCALE = 8.0
Y_MARGIN = 1.1  # the axis 10 % beyond the largest series kept on it


def _part(t, part):
    return t <= STARTUP if part == "startup" else t >= STARTUP


def _extent(t, y, part) -> tuple:
    """(low, high, 99th percentile of |y|, largest |y|) of a series (K, m) in the start-up
    panel or the rest of the run, finite samples only."""
    values = y[_part(t, part)]
    values = values[np.isfinite(values)]
    if not values.size:
        return 0.0, 0.0, 0.0, 0.0
    return (float(values.min()), float(values.max()), float(np.percentile(np.abs(values), 99)),
            float(np.max(np.abs(values))))


def _is_noisy(t, y) -> bool:
    """Whether a series (K, m) moves by more than NOISY_STEP of its 99 % range from one
    sample to the next, typically (median), after the start-up."""
    values = y[_part(t, "main")]
    values = values[np.all(np.isfinite(values), axis=1)]
    if len(values) < 10:
        return False
    scale = float(np.percentile(np.abs(values), 99))
    return scale > 0 and float(np.median(np.abs(np.diff(values, axis=0)))) > NOISY_STEP * scale


def _blocks(t, y):
    """(block centre times, min, mean, max) of y over blocks of BLOCK_S."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else BLOCK_S
    size = max(int(round(BLOCK_S / dt)), 1)
    count = len(t) // size
    if count == 0:
        return t, y, y, y
    shaped = y[:count * size].reshape((count, size) + np.shape(y)[1:])  # m columns kept
    centres = t[:count * size].reshape(count, size).mean(axis=1)
    return centres, np.nanmin(shaped, axis=1), np.nanmean(shaped, axis=1), np.nanmax(shaped, axis=1)


def _draw_band(panel, t, y, look, shade=True):
    """A noisy series on a panel pair: its block mean as the line, its block range as a
    translucent band (left out when the series is off the scale)."""
    centres, low, mean, high = _blocks(t, y)
    panel.plot(centres, mean, look, STARTUP)
    if shade:
        for part, ax in (("startup", panel.startup), ("main", panel.main)):
            keep = _part(centres, part)
            for c in range(1 if np.ndim(low) == 1 else np.shape(low)[1]):  # one band per constraint
                lo, hi = (low, high) if np.ndim(low) == 1 else (low[:, c], high[:, c])
                ax.fill_between(centres[keep], lo[keep], hi[keep], color=look.color,
                                alpha=0.12, lw=0, zorder=1.5)


def _robust_limits(extents):
    """((low, high) or None, {indices off the scale}) for one panel's series extents
    (low, high, p99 |y|): off the scale, the series above OFF_SCALE times the median p99
    (never more than half); the axis spans the others (and 0) with a margin. None: a
    single series."""
    if len(extents) < 2:
        return None, set()
    typical = float(np.median([e[2] for e in extents]))
    off = {i for i, e in enumerate(extents) if e[2] > OFF_SCALE * typical}
    if len(off) > len(extents) // 2:
        off = set()
    kept = [e for i, e in enumerate(extents) if i not in off]
    low, high = min(min(e[0] for e in kept), 0.0), max(max(e[1] for e in kept), 0.0)
    pad = (Y_MARGIN - 1.0) * max(high - low, 1e-12)
    return (low - pad, high + pad), off


def _num3(value) -> str:
    return f"{value:.3g}"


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
             "sensing": r.combination.sensing, "recovery": r.combination.recovery,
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
        rows = [Row(Combination(m["estimator"], m["controller"], m.get("sensing"), m.get("recovery")),
                    m["status"], m["message"],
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


def refuse_varied(overrides, keep_sensing=False) -> None:
    """ConfigError for an override of a setting compare sets per row (VARIED; and the
    [sensing] section unless one condition is the scenario's own), also when given inside a
    table (--set 'observer={kind="momentum"}')."""
    from .configio import parse_override

    for text in overrides:
        keys, value = parse_override(text)
        flat = {".".join(keys): value}
        while any(isinstance(v, dict) for v in flat.values()):
            flat = {(f"{k}.{sub}" if isinstance(v, dict) else k): (v[sub] if isinstance(v, dict) else v)
                    for k, v in flat.items() for sub in (v if isinstance(v, dict) else (None,))}
        for key, item in flat.items():
            if key.split(".")[0] == "sensing" and not keep_sensing:
                raise ConfigError(key, item, "compare sets the [sensing] section per condition "
                                  "(--sensing ideal paper-realistic); add --sensing scenario to "
                                  "run the scenario's own sensing with your --set")
            if key in VARIED:
                option = VARIED[key]
                example = {"--estimators": "--estimators gpi-k4 momentum",
                           "--recovery": "--recovery eq25 least-squares"}.get(
                    option, "--controllers adaptive-hybrid pd-pi")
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

    sensing = tuple(getattr(args, "sensing", None) or DEFAULT_SENSING)
    recovery = tuple(getattr(args, "recovery", None) or (DEFAULT_RECOVERY,))
    refuse_varied(args.overrides, keep_sensing="scenario" in sensing)
    base = scenarios.load(args.scenario, args.overrides)
    combinations = plan(matrix(args.estimators, args.controllers), sensing, recovery)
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
            "sensing": row.combination.sensing, "force_recovery": _recovery_of(row),
            "observer_settings": row.observer_settings,
            "controller_settings": row.controller_settings, "status": row.status, "message": row.message, "diverged_at_s": row.diverged_at,
            "in_contact": row.in_contact, "runtime_s": row.runtime, "metrics": row.metrics}
