"""`sensorless report RUN_DIR`: one self-contained HTML page of saved results.

Nothing is simulated and nothing is fetched: figures are drawn from the saved data with the
project's plotting functions (`plots`) and embedded as PNG data URIs; styles are inline; the
page's Content-Security-Policy forbids every network request. What a folder gets:

- a run folder (`sensorless run`: result.npz, run.json, scenario.toml): its figures, the
  window metrics with one definition per figure, contact, the resolved scenario and the
  provenance;
- a `reproduce` folder: Figs. 2-4 drawn from its runs, then every run as above;
- a `compare` folder: comparison.csv as tables (one per metric window) and its figures;
- a sweep folder (results/*.parquet): one summary table over all its chunks, the study's
  figures and the members that diverged; a damaged chunk is left out and named (needs
  pyarrow and pandas);
- a folder of any of these: each of them, in name order.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from pathlib import Path

from .atomic import write_text
from .errors import ConfigError
from .metrics import DEFINITIONS, contact_intervals, summary
from .results import Result

RUN_FILES = ("result.npz", "run.json", "scenario.toml")
FIGURE_DPI = 110  # readable on screen, keeps a reproduce report near 1 MB
MAX_SWEEP_ROWS = 50

CSS = """
body { font: 14px/1.45 system-ui, sans-serif; max-width: 75em; margin: 2em auto; padding: 0 1em;
       color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.3em; border-bottom: 1px solid #ccc; margin-top: 2em; }
h3 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
th { background: #f3f3f3; } td.l, th.l { text-align: left; white-space: nowrap; }
.wide { overflow-x: auto; }
pre { background: #f7f7f7; padding: 0.6em; white-space: pre-wrap; font-size: 0.85em; }
summary { cursor: pointer; }
figure { display: inline-block; margin: 0.5em 1em 0.5em 0; vertical-align: top; }
figcaption { font-size: 0.85em; color: #555; }
img { max-width: 100%; }
.partial { color: #b00; font-weight: bold; }
dl { font-size: 0.85em; } dt { font-weight: bold; } dd { margin: 0 0 0.3em 1.5em; }
"""

# No network request of any kind: images only as data: URIs, styles only inline.
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"

# Window-table columns: (metric key, heading, decimals).
WINDOW_COLUMNS = (
    ("max_abs_force_tracking_N", "max abs(λ − λ_d) N", 3),
    ("rms_force_tracking_N", "RMS λ − λ_d N", 3),
    ("max_abs_force_estimation_N", "max abs(λ̂ − λ) N", 3),
    ("mean_force_estimation_N", "mean λ̂ − λ N", 3),
    ("max_tip_position_error_mm", "max tip error mm", 3),
    ("max_abs_orientation_error_deg", "max abs(ϕ error) deg", 4),
    ("rms_velocity_estimation_rad_s", "RMS ‖q̇̂ − q̇‖ rad/s", 4),
    ("min_lam_N", "min λ N", 2),
)

# A spatial run's headings (its orientation error is the angle of R_d^T R), and those of
# m > 1 constraints (figures over all constraints; per constraint in a table of their own).
SPATIAL_HEADINGS = {"max_abs_orientation_error_deg": "max orientation error deg (angle of R_dᵀR)"}
MULTI_CONSTRAINT_HEADINGS = {
    "max_abs_force_tracking_N": "max abs(λ − λ_d) N, any constraint",
    "rms_force_tracking_N": "RMS ‖λ − λ_d‖ N",
    "max_abs_force_estimation_N": "max abs(λ̂ − λ) N, any constraint",
    "mean_force_estimation_N": "mean Σ(λ̂ − λ) N",
    "min_lam_N": "min λ N, any constraint",
}


def _e(text) -> str:
    return html.escape(str(text))


def _is_run(folder: Path) -> bool:
    return all((folder / f).is_file() for f in RUN_FILES)


def _is_compare(folder: Path) -> bool:
    return (folder / "comparison.csv").is_file()


def _is_sweep(folder: Path) -> bool:
    return ((folder / "study.json").is_file() and (folder / "results").is_dir()
            and any((folder / "results").glob("*.parquet")))


def png_data_uri(fig) -> str:
    """A matplotlib Figure as a PNG data: URI."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _file_data_uri(path: Path) -> str:
    mime = {".png": "image/png", ".svg": "image/svg+xml"}[path.suffix.lower()]
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figure(uri, caption) -> str:
    return (f'<figure><img src="{uri}" alt="{_e(caption)}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def _table(head, rows, left=1) -> str:
    """An HTML table; the first `left` columns are left-aligned (names), the rest numbers."""
    cls = lambda i: ' class="l"' if i < left else ""  # noqa: E731
    out = ['<div class="wide"><table><tr>' + "".join(f"<th{cls(i)}>{_e(h)}</th>" for i, h in enumerate(head))
           + "</tr>"]
    for row in rows:
        out.append("<tr>" + "".join(f"<td{cls(i)}>{_e(c)}</td>" for i, c in enumerate(row))
                   + "</tr>")
    return "\n".join(out) + "</table></div>"


def _definitions(pairs) -> str:
    """Definition list of (heading, metric key): what each column means."""
    items = "".join(f"<dt>{_e(h)} <code>({_e(k)})</code></dt><dd>{_e(DEFINITIONS[k])}</dd>"
                    for h, k in pairs if k in DEFINITIONS)
    return f"<dl>{items}</dl>" if items else ""


def _number(value, decimals):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{decimals}f}"


# ---- one run ---------------------------------------------------------------------------

def run_figures(result) -> list[tuple[str, object]]:
    """(caption, Figure) for one run: pose (Fig. 2 style) and forces (Fig. 3, or Fig. 4's
    layout when the plant's parameters change inside the run); a spatial run's figures
    (`plots_spatial`: forces per constraint, the tool point in space)."""
    from . import plots

    if getattr(result, "spatial", False):
        from .plots_spatial import CAPTIONS, spatial_figures

        return [(CAPTIONS[name], fig) for name, fig in spatial_figures(result).items()]
    change = result.scenario.plant.parameter_change.time_s
    force = (plots.figure4(result) if change <= float(result.t[-1])
             else plots.figure3(result))
    return [("tool pose and its desired values", plots.figure2(result)),
            ("contact force: true λ, estimate λ̂, desired λ_d and their errors", force)]


def _window_columns(result):
    """WINDOW_COLUMNS with the headings of this run: a spatial run's orientation error is
    a rotation angle; with m > 1 constraints the force figures are over all of them."""
    m = 1 if result.lam.ndim == 1 else result.lam.shape[1]
    headings = dict(SPATIAL_HEADINGS) if getattr(result, "spatial", False) else {}
    if m > 1:
        headings.update(MULTI_CONSTRAINT_HEADINGS)
    return tuple((k, headings.get(k, h), d) for k, h, d in WINDOW_COLUMNS)


def _window_table(metrics, result) -> str:
    columns = _window_columns(result)
    rows = []
    for w in metrics["windows"]:
        if not w.get("samples"):
            continue
        rows.append([f"{w['start']:g}–{w['end']:g}", w["samples"],
                     *(_number(w.get(k), d) for k, _, d in columns)])
    head = ["window s", "samples", *(h for _, h, _ in columns)]
    return (_table(head, rows) + _per_constraint_table(metrics, result)
            + _definitions([("samples", "samples"), *((h, k) for k, h, _ in columns)]))


def _per_constraint_table(metrics, result) -> str:
    """With m > 1 constraints: each constraint's largest force errors per window."""
    from .metrics import per_constraint_maxima

    m = 1 if result.lam.ndim == 1 else result.lam.shape[1]
    if m == 1:
        return ""
    rows = [[f"{w['start']:g}–{w['end']:g}", *(_number(v, 3) for v in per[0]),
             *(_number(v, 3) for v in per[1])]
            for w, per in zip(metrics["windows"], per_constraint_maxima(result)) if per]
    head = ["window s", *(f"max abs(λ{r} − λ_d{r}) N" for r in range(1, m + 1)),
            *(f"max abs(λ̂{r} − λ{r}) N" for r in range(1, m + 1))]
    return (f"<p>Per constraint (m = {m}; constraint r is the CSV's lam_r, lam_hat_r, "
            f"lam_des_r):</p>" + _table(head, rows))


def _provenance_table(provenance) -> str:
    rows = [[k, json.dumps(v) if isinstance(v, (list, dict)) else v]
            for k, v in provenance.items()]
    return _table(["provenance", "value"], rows, left=2)


def run_section(folder: Path, *, figures=True, title=None) -> str:
    """The HTML of one saved run."""
    result = Result.load(folder)
    metrics = summary(result)
    sc = result.scenario
    provenance = json.loads((folder / "run.json").read_text())["provenance"]
    parts = [f"<h2>{_e(title or sc.name)}</h2>"]
    if sc.description:
        parts.append(f"<p>{_e(sc.description)}</p>")
    if not result.complete:
        parts.append(f'<p class="partial">PARTIAL RUN: {_e(result.status)}</p>')
    parts.append(f"<p>Estimator: {_e(sc.observer.design_label())}, parameter model "
                 f"<code>{_e(sc.observer.model)}</code>; controller <code>{_e(sc.controller.kind)}"
                 f"</code>; {len(result.t)} samples at T = {sc.control_period:g} s.</p>")
    if figures:
        parts += [_figure(png_data_uri(fig), caption) for caption, fig in run_figures(result)]
    parts += ["<h3>Errors per time window</h3>", _window_table(metrics, result)]
    lost = contact_intervals(result)
    parts.append(f"<p>Largest constraint value abs(φ): {metrics['max_abs_constraint_m']:.3g} m. "
                 + ("Contact kept throughout (λ > 0)." if not lost else
                    f"Contact lost {len(lost)} time(s), from t = {lost[0]['start']:.3f} s.")
                 + "</p>")
    parts += ["<h3>Resolved scenario</h3>",
              "<details><summary>scenario.toml (every setting; rerun it with "
              f"<code>sensorless run {_e(folder.name)}/scenario.toml</code>)</summary>"
              f"<pre>{_e((folder / 'scenario.toml').read_text())}</pre></details>",
              "<h3>Provenance</h3>", _provenance_table(provenance)]
    return "\n".join(parts)


# ---- reproduce, compare, sweep ---------------------------------------------------------

def reproduce_section(folder: Path, runs: list[Path]) -> str:
    """Figs. 2-4 of a reproduce folder, drawn from its runs."""
    from . import plots

    by_name = {p.name: p for p in runs}
    if not {"paper-fig2-3", "paper-fig4"} <= set(by_name):
        return ""
    fig23 = Result.load(by_name["paper-fig2-3"])
    fig4 = Result.load(by_name["paper-fig4"])
    nominal = (Result.load(by_name["paper-fig4-nominal-observer"])
               if "paper-fig4-nominal-observer" in by_name else None)
    figures = [("Fig. 2: tool pose (paper-fig2-3)", plots.figure2(fig23)),
               ("Fig. 3: contact force (paper-fig2-3)", plots.figure3(fig23)),
               ("Fig. 4: the parameter change at 2.5 s (paper-fig4"
                + (", nominal observer overlaid)" if nominal else ")"),
                plots.figure4(fig4, overlay=nominal))]
    return "<h2>The paper's figures</h2>\n" + "\n".join(
        _figure(png_data_uri(fig), caption) for caption, fig in figures)


def compare_section(folder: Path) -> str:
    """comparison.csv as one table per metric window, and the comparison's figures; the
    headings are those of the compared scenario's geometry (compare.figure_headings: an
    arm in 3-D, m > 1 constraints) when its scenario.toml is there."""
    from .compare import MD_COLUMNS, figure_headings
    from .configio import load_scenario_file
    from .metrics import COMPARISON_FIGURES

    decimals = {key: d for _, keys, d in MD_COLUMNS for key in keys}  # as comparison.md
    scenario_file = folder / "scenario.toml"
    figures = (figure_headings(load_scenario_file(scenario_file), COMPARISON_FIGURES)
               if scenario_file.is_file() else COMPARISON_FIGURES)
    with open(folder / "comparison.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return f"<h2>Comparison in {_e(folder.name)}</h2><p>comparison.csv has no rows.</p>"
    windows = list(dict.fromkeys(k.split(".", 1)[0] for k in rows[0] if "." in k))
    parts = [f"<h2>Comparison: {_e(rows[0]['scenario'])}</h2>",
             f"<p>Observer parameter model: <code>{_e(rows[0]['observer_model'])}</code>.</p>"]
    for window in windows:
        head = ["estimator", "controller", "sensing", "force recovery", "status",
                *(f"{h} {u}" for _, h, u in figures)]
        body = []
        for row in rows:
            cells = [row["estimator"], row["controller"], row.get("sensing", ""),
                     row.get("force_recovery", ""), row["status"]]
            for key, _, _ in figures:
                raw = row.get(f"{window}.{key}", "")
                cells.append(_number(float(raw), decimals.get(key, 3)) if raw else "—")
            body.append(cells)
        parts += [f"<h3>window: {_e(window.replace('_', ' '))}</h3>", _table(head, body, left=5)]
    parts.append(_definitions([(h, k) for k, h, _ in figures]))
    parts += [_figure(_file_data_uri(p), p.stem.replace("_", " "))
              for p in sorted(folder.glob("*.png"))]
    return "\n".join(parts)


def sweep_section(folder: Path, damaged=None) -> str:
    """A sweep folder as one section: the members' counts, one summary table over all
    its chunks (each stored metric and window: members with a value, min, 5 %, median,
    95 %, max over the members that ran to the end), the study's figures
    (`sweep.plot.sweep_figures`, drawn from the chunks), and the members that diverged.
    Damaged chunks (`sweep.store.scan`) are left out and named; `damaged` collects them
    for the command's one line each."""
    parts = [f"<h2>Sweep: {_e(folder.name)}</h2>"]
    try:
        import pyarrow  # noqa: F401
        import pandas  # noqa: F401
    except ImportError:
        return parts[0] + "<p>Reading the sweep's Parquet tables needs pyarrow and pandas " \
                          "(pip install 'sensorless[sweep]'); they are not shown.</p>"
    import numpy as np

    from .sweep.plot import _manifest, sweep_figures
    from .sweep.store import read, scan

    manifest = _manifest(folder)
    valid, bad = scan(folder)
    if damaged is not None:
        damaged.extend(bad)
    if manifest.get("description"):
        parts.append(f"<p>{_e(manifest['description'])}</p>")
    if bad:
        parts.append('<p class="partial">Damaged chunks, left out (a rerun of the sweep moves '
                     "them to damaged/ and runs their members again): "
                     + "; ".join(f"{_e(p.name)} ({_e(why)})" for p, why in bad) + "</p>")
    if not valid:
        return "\n".join(parts + ["<p>No readable chunk.</p>"])
    frame = read(folder)
    ok = frame["status"] == "ok"
    axes = [a["setting"] for a in manifest.get("axes", [])]
    total = manifest.get("members")
    parts.append(f"<p>{len(frame)} members stored"
                 + (f" of the study's {total}" if isinstance(total, int) else "")
                 + f" in {len(valid)} chunks: {int(ok.sum())} ran to the end, "
                 f"{int((~ok).sum())} diverged. Axes: "
                 + ", ".join(f"<code>{_e(a)}</code>" for a in axes) + ".</p>")
    metric_columns = [c for c in frame.columns if "@" in c]
    rows = []
    for column in metric_columns:
        values = frame.loc[ok, column].to_numpy(float)
        values = values[np.isfinite(values)]
        if len(values):
            q = np.percentile(values, [0, 5, 50, 95, 100])
            rows.append([column, len(values), *(f"{v:.4g}" for v in q)])
        else:
            rows.append([column, 0, *("—",) * 5])
    parts += ["<h3>Summary over all members</h3>",
              _table(["metric@window s", "members", "min", "5 %", "median", "95 %", "max"], rows),
              _definitions([(c, c.split("@")[0]) for c in metric_columns
                            if c.endswith("@run")])]
    import matplotlib.pyplot as plt

    figures = sweep_figures(folder, frame=frame)
    parts.append("<h3>Figures</h3>")
    for metric, fig in figures.items():
        parts.append(_figure(png_data_uri(fig), metric))
        plt.close(fig)
    failed = frame[~ok]
    parts.append(f"<h3>Members that diverged ({len(failed)})</h3>")
    if len(failed):
        shown = failed.head(MAX_SWEEP_ROWS)
        body = [[int(r["member"]), *(_cell(r[a]) for a in axes), _cell(r["diverged_at_s"]),
                 r["divergence"]] for _, r in shown.iterrows()]
        parts.append(_table(["member", *axes, "diverged at s", "quantity"], body, left=0))
        if len(failed) > len(shown):
            parts.append(f"<p>(first {len(shown)} of {len(failed)}; every row is in "
                         "results/*.parquet)</p>")
    else:
        parts.append("<p>None.</p>")
    return "\n".join(parts)


def _cell(value):
    return _number(value, 4) if isinstance(value, float) else value


# ---- the page --------------------------------------------------------------------------

def sections(folder: Path, depth=0, damaged=None) -> list[str]:
    """The HTML sections for `folder` (see the module docstring); `damaged` collects the
    sweep chunks that could not be read."""
    if _is_run(folder):
        return [run_section(folder)]
    out = []
    if _is_compare(folder):
        out.append(compare_section(folder))
    if _is_sweep(folder):
        out.append(sweep_section(folder, damaged))
    runs = sorted(p for p in folder.iterdir() if p.is_dir() and _is_run(p))
    if runs:
        out.append(reproduce_section(folder, runs))
        out += [run_section(p, figures=False, title=f"{p.name}") for p in runs]
    if depth == 0 and not out:
        for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
            out += sections(sub, depth + 1, damaged)
    return [s for s in out if s]


def page(folder, damaged=None) -> str:
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError("RUN_DIR", str(folder), "no such folder")
    body = sections(folder, damaged=damaged)
    if not body:
        raise ConfigError("RUN_DIR", str(folder), "holds no saved run, comparison or sweep "
                                                  "(nothing to report)")
    note = "<p>Generated by <code>sensorless report</code> from the saved results.</p>"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta http-equiv=\"Content-Security-Policy\" content=\"{CSP}\">"
            f"<title>sensorless report: {_e(folder.resolve().name)}</title>"
            f"<style>{CSS}</style></head><body>"
            f"<h1>sensorless report: {_e(folder.resolve().name)}</h1>{note}"
            + "\n".join(body) + "</body></html>\n")


def write_report(folder, out=None, damaged=None) -> Path:
    """Write the page (`page`) to `out` (default RUN_DIR/report.html), atomically;
    `damaged` (a list) collects the sweep chunks left out as unreadable."""
    folder = Path(folder)
    target = Path(out) if out is not None else folder / "report.html"
    from .outdir import check_output_file

    check_output_file(target, "--out" if out is not None else "RUN_DIR")
    return write_text(target, page(folder, damaged))


def command(args) -> int:
    import sys

    damaged = []
    path = write_report(args.run_dir, args.out, damaged)
    for chunk, why in damaged:
        print(f"sensorless: warning: {chunk} is damaged ({why}); left out of the report",
              file=sys.stderr)
    if getattr(args, "json", False):
        print(json.dumps({"command": "report", "file": str(path)}))
    elif not getattr(args, "quiet", False):
        print(f"wrote {path}")
    return 0


def register(sub, parser_class=None):
    """Add `report` to the CLI's subparsers; returns (name, handler)."""
    parser = sub.add_parser(
        "report", help="one self-contained HTML page of a saved run, reproduce, compare or sweep folder",
        description="Write one self-contained HTML file (figures embedded, metric tables with "
                    "their definitions, the resolved scenario, provenance) from saved results; "
                    "it simulates nothing and the page makes no network request.")
    parser.add_argument("run_dir", metavar="RUN_DIR",
                        help="folder written by run, reproduce, compare or sweep")
    parser.add_argument("--out", default=None, help="output file (default: RUN_DIR/report.html)")
    parser.add_argument("--quiet", "-q", action="store_true", help="print nothing on stdout")
    parser.add_argument("--json", action="store_true", help="print the written file as JSON")
    return "report", command
