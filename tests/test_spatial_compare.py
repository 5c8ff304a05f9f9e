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
            # ideal sensors (the true velocity and contact force at the sample) track the
            # force better than GPI k = 2 from the joint angles alone: docs/spatial.md
            # measures 2-4x in RMS and 8-12x in max over 10 s (0.011 / 0.118 N against
            # 0.003 / 0.010 N adapting); asserted here is only the order, not the factor
            assert float(oracle[key]) < float(gpi[key]), (controller, key)
