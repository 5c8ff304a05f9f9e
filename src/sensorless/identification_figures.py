"""Figures of the online identification (issue 13): `reproduce`'s comparison of observer
models on paper-fig4-identified and paper-realistic-identified, and the Monte Carlo over
random model errors (docs/identification.md).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from . import plots, scenarios

SCENARIOS = ("paper-fig4-identified", "paper-realistic-identified")
MODELS = ("nominal", "adaptive", "identified")  # compared, in this order
# issue 13's windows: the force estimate after 4.5 s; tracking after the change / stop
TRACKING_WINDOW = {"paper-fig4-identified": (3.5, 10.0), "paper-realistic-identified": (3.5, 6.0)}
ESTIMATION_WINDOW = (4.5, 10.0)
RMS_WINDOW = (0.5, 10.0)


def _mask(result, window):
    a, b = window
    return (result.t >= a) & (result.t < b + 1e-9)


def figures(result, tracking_window) -> dict:
    """Issue 13's figures of one run (N): mean abs(lam_hat - lam) over 4.5-10 s, max and
    RMS abs(lam - lam_des) over the scenario's tracking window and 0.5-10 s."""
    if not len(result.t):
        return {"complete": False}
    e = result.lam_hat - result.lam
    d = result.lam - result.lam_des
    est, trk, rms = _mask(result, ESTIMATION_WINDOW), _mask(result, tracking_window), _mask(result, RMS_WINDOW)
    def stat(f, m):
        return float(f(m)) if np.any(m) else None
    return {
        "complete": bool(result.complete),
        "mean_abs_force_estimation_N_4.5-10": stat(lambda m: np.mean(np.abs(e[m])), est),
        f"max_abs_force_tracking_N_{tracking_window[0]:g}-{tracking_window[1]:g}":
            stat(lambda m: np.max(np.abs(d[m])), trk),
        "rms_force_tracking_N_0.5-10": stat(lambda m: np.sqrt(np.mean(d[m] ** 2)), rms),
    }


def comparison_runs(run) -> dict:
    """{(scenario, model): Result} for the scenarios and observer models compared; run(sc)
    runs one scenario (simulate, or the CLI's wrapper of it)."""
    out = {}
    for name in SCENARIOS:
        for model in MODELS:
            sc = scenarios.load(name) if model == "identified" else \
                scenarios.load(name, [f"observer.model={model}"])
            out[(name, model)] = run(sc)
    return out


def comparison_figure(results) -> Figure:
    """Two columns (the scenarios), rows lam_hat - lam and lam - lam_des, one line per
    observer model."""
    with plots.matplotlib.rc_context(plots.STYLE):
        fig = Figure(figsize=(plots.WIDTH, 4.2), layout="constrained")
        axes = fig.subplots(2, 2, sharex=True)
        for col, name in enumerate(SCENARIOS):
            for i, model in enumerate(MODELS):
                r = results[(name, model)]
                m = r.t >= 0.5  # after the observer's start-up transient
                look = plots.series_style(i)
                label = f"observer model {model}" + ("" if r.complete else " (diverged)")
                axes[0, col].plot(r.t[m], (r.lam_hat - r.lam)[m], label=label, **look)
                axes[1, col].plot(r.t[m], (r.lam - r.lam_des)[m], **look)
            axes[0, col].set_title(name, loc="left")
            axes[1, col].set_xlabel("t [s]")
        axes[0, 0].set_ylabel("λ̂ − λ [N]")
        axes[1, 0].set_ylabel("λ − λ_d [N]")
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=3, frameon=False,
                   fontsize=plots.NOTE_SIZE + 0.5)
        plots._heading(fig, "after 0.5 s: the paper's observer on the believed model (nominal), on "
                            "the controller's p̂ (adaptive),\nand with online identification "
                            "(identified, docs/identification.md)")
    return fig


def write_comparison(out_dir, run):
    """Run the comparison, write identification.png into out_dir; (paths, metrics)."""
    results = comparison_runs(run)
    path = plots.save_figure(comparison_figure(results), out_dir / "identification.png")
    metrics = {name: {model: figures(results[(name, model)], TRACKING_WINDOW[name])
                      for model in MODELS} for name in SCENARIOS}
    metrics["figure"] = path.name
    return [path], metrics


def monte_carlo(seeds, relative=0.1, base="paper-fig4-nominal-observer",
                models=("nominal", "identified"),
                threads=None, overrides=()):
    """Mean abs(lam_hat - lam) over 4.5-10 s for random model errors of +-relative
    (`model_error`, one seed each), per observer model: {model: array}, run as one batch;
    `overrides` ("key=value", as `--set`) apply to every run."""
    from .batch import simulate_batch

    out = {}
    for model in models:
        variants = [scenarios.load(base, [f"observer.model={model}", f"model_error.relative={relative}",
                                          f"model_error.seed={seed}", *overrides]) for seed in seeds]
        results = simulate_batch(variants, keep="all", threads=threads)
        out[model] = np.array([np.mean(np.abs((r.lam_hat - r.lam)[_mask(r, ESTIMATION_WINDOW)]))
                               if r.complete else np.inf for r in results])
    return out


def monte_carlo_figure(errors, title) -> Figure:
    """Histogram (log bins) of the per-run mean abs(lam_hat - lam), one per observer model,
    with each 95th percentile marked."""
    with plots.matplotlib.rc_context(plots.STYLE):
        fig = Figure(figsize=(plots.WIDTH, 2.6), layout="constrained")
        ax = fig.subplots()
        finite = np.concatenate([e[np.isfinite(e)] for e in errors.values()])
        bins = np.geomspace(max(finite.min(), 1e-3) * 0.8, finite.max() * 1.25, 40)
        for i, (model, e) in enumerate(errors.items()):
            look = plots.series_style(i)
            p95 = np.percentile(e, 95)
            ax.hist(e[np.isfinite(e)], bins=bins, histtype="step", color=look.get("color"),
                    label=f"{model}: 95th pct {p95:.2f} N")
            ax.axvline(p95, color=look.get("color"), linestyle=(0, (4, 2)), linewidth=0.8)
        ax.axvline(1.0, color="0.4", linewidth=0.8, label="target 1 N")
        ax.set_xscale("log")
        ax.set_xlabel("mean abs(λ̂ − λ) over 4.5–10 s [N]")
        ax.set_ylabel("runs")
        fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=3,
                   frameon=False, fontsize=plots.NOTE_SIZE + 0.5)
        plots._heading(fig, title)
    return fig


def main(argv=None) -> int:
    """python -m sensorless.identification_figures OUT_DIR [FIRST_SEED N [BASE]]
    [--set KEY=VALUE ...]: the Monte Carlo figure and its numbers (JSON) for seeds
    FIRST_SEED .. FIRST_SEED + N - 1 (default 0, 100) on BASE (default
    paper-fig4-nominal-observer: the model error and Fig. 4's +-5 % change at 2.5 s),
    observer models nominal and identified; each --set applies to every run (e.g.
    observer.identification.disturbance_data=applied)."""
    import json
    import sys
    from pathlib import Path

    args = list(sys.argv[1:] if argv is None else argv)
    overrides = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--set"]
    args = [a for i, a in enumerate(args) if a != "--set" and (i == 0 or args[i - 1] != "--set")]
    out = Path(args[0] if args else ".")
    first, count = (int(args[1]), int(args[2])) if len(args) >= 3 else (0, 100)
    base = args[3] if len(args) >= 4 else "paper-fig4-nominal-observer"
    seeds = range(first, first + count)
    errors = monte_carlo(seeds, base=base, overrides=overrides)
    stats = {model: {"p95_N": float(np.percentile(e, 95)), "median_N": float(np.median(e)),
                     "max_N": float(np.max(e)), "diverged": int(np.sum(~np.isfinite(e)))}
             for model, e in errors.items()}
    title = (f"{base}: {count} random model errors of ±10 % (model_error.seed "
             f"{first}–{first + count - 1})\nobserver and controller start from the same "
             "wrong model; observer model nominal vs identified")
    path = plots.save_figure(monte_carlo_figure(errors, title),
                             out / f"identification-monte-carlo-{base}-{first}-{first + count - 1}.png")
    print(json.dumps({"base": base, "seeds": [first, first + count - 1], "figure": str(path),
                      "overrides": overrides, **stats}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
