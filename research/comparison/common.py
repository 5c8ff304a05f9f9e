"""Shared definitions of the comparison research scripts (tune.py, force_recovery.py).

Only public APIs of the package are used to run: sensorless.scenarios.load(name, overrides),
sensorless.simulate_batch and sensorless.metrics. See docs/comparison-method.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sensorless import scenarios

SCENARIOS = ("paper-fig2-3", "paper-fig4-nominal-observer")
WINDOW = (0.5, 10.0)  # s: after the observers' start-up (compare.STARTUP) to the end
TIP_WEIGHT = 1.0  # N per mm: 1 mm of peak tip error counts like 1 N of RMS force error


def realistic_sensing_overrides() -> list[str]:
    """--set overrides that give a scenario paper-realistic's [sensing] section (quantisation,
    noise, delay) and nothing else of paper-realistic; read from the registered file."""
    sensing = scenarios.load("paper-realistic").sensing
    out = []
    for f in dataclasses.fields(sensing):
        value = getattr(sensing, f.name)
        if isinstance(value, (tuple, list)):
            text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        else:
            text = repr(value)
        out.append(f"sensing.{f.name}={text}")
    return out


CONDITIONS = {"ideal": [], "realistic-sensing": realistic_sensing_overrides()}


def combine_windows(row_windows, start=WINDOW[0]):
    """RMS force tracking / estimation, max tip error and min lam over t >= start from the
    streamed spec windows of a BatchMetrics member (windows starting at or after `start`)."""
    rows = [w for w in row_windows if w["window"][0] >= start and w.get("samples", 0) > 0]
    if not rows:
        return None
    count = sum(w["samples"] for w in rows)

    def rms(key):
        return float(np.sqrt(sum(w[key] ** 2 * w["samples"] for w in rows) / count))

    return {"samples": count,
            "rms_force_tracking_N": rms("rms_force_tracking_N"),
            "rms_force_estimation_N": rms("rms_force_estimation_N"),
            "max_tip_position_error_mm": max(w["max_tip_position_error_mm"] for w in rows),
            "min_lam_N": min(w["min_lam_N"] for w in rows),
            "rms_torque_Nm": rms("rms_torque_Nm"),
            "max_abs_torque_Nm": max(w["max_abs_torque_Nm"] for w in rows)}


def score(figures) -> float:
    """J = RMS(lam - lam_des) [N] + TIP_WEIGHT * max tip error [mm] over WINDOW; inf for a
    run that diverged, lost contact (lam <= 0) or could not be built."""
    if figures is None or not figures["min_lam_N"] > 0:
        return float("inf")
    return figures["rms_force_tracking_N"] + TIP_WEIGHT * figures["max_tip_position_error_mm"]
