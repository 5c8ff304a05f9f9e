"""`sensorless compare` on a spatial scenario (issue 12, item 4): the ideal-sensor and
no-adaptation rows of `panda-table-circle`, shortened to 2 s (the circle's first half)."""

from __future__ import annotations

import csv

import pytest

pytest.importorskip("pinocchio")

from sensorless.cli import main  # noqa: E402


def test_panda_compare_has_the_ideal_sensor_and_no_adaptation_rows(tmp_path):
    out = tmp_path / "cmp"
    status = main(["compare", "panda-table-circle", "--estimators", "gpi-k2", "oracle",
                   "--controllers", "adaptive-hybrid", "fixed-parameter", "--sensing", "ideal",
                   "--set", "duration=2.0", "--out", str(out), "--quiet"])
    assert status == 0
    with open(out / "comparison.csv", newline="", encoding="utf-8") as fh:
        rows = {(r["estimator"], r["controller"]): r for r in csv.DictReader(fh)}
    pairs = {(e, c) for e in ("gpi-k2", "oracle") for c in ("adaptive-hybrid", "fixed-parameter")}
    assert set(rows) == pairs
    assert all(r["status"] == "complete" and r["in_contact"] == "true" for r in rows.values())
    for controller in ("adaptive-hybrid", "fixed-parameter"):
        gpi, oracle = rows["gpi-k2", controller], rows["oracle", controller]
        for figure in ("rms_force_tracking_N", "max_abs_force_tracking_N"):
            key = f"after_startup.{figure}"
            # With the designed observer (omega0 T = 0.1) GPI k = 2 from the joint angles
            # tracks the force as well as the ideal sensors, whose force is one sample late
            # (2 s at this commit: 0.0032 / 0.0085 N against 0.0055 / 0.0094 N, RMS / max,
            # docs/spatial.md); at omega0 T = 0.05 it was 2-4x worse in RMS. Asserted: within
            # 1.5x of the ideal sensors and below 0.02 N (0.1 % of the 20 N pressed).
            assert float(gpi[key]) <= 1.5 * float(oracle[key]), (controller, key)
            assert float(gpi[key]) < 0.02 and float(oracle[key]) < 0.02, (controller, key)
