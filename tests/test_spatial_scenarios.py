"""The spatial scenarios in the compiled loop: measured error bounds, constraint drift, and
the general-form CSV of a spatial run."""

import csv

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless import metrics, scenarios  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402

# (start, end) s: the observer's start-up, the circle (4 s from t = 0) and its settling,
# the rest at rest on the table
WINDOWS = ((0.0, 0.5), (0.5, 4.5), (4.5, 10.0))


@pytest.fixture(scope="module")
def panda_run():
    return simulate(scenarios.load("panda-table-circle"))


def test_panda_table_circle_bounds(panda_run):
    """Measured at git 'panda-table-circle' commit: circle window max |lam - lam_des| 0.12 N,
    max |lam_hat - lam| 0.24 N, tool point 0.027 mm, orientation 0.007 deg; at rest 2e-4 N.
    The bounds are about 1.6x those (rounding differs across platforms, not the physics)."""
    r = panda_run
    assert r.complete
    start, circle, rest = (metrics.window_metrics(r, a, b, last=(b == 10.0)) for a, b in WINDOWS)
    assert circle["max_abs_force_tracking_N"] < 0.2
    assert circle["max_abs_force_estimation_N"] < 0.4
    assert circle["max_tip_position_error_mm"] < 0.05
    assert circle["max_abs_orientation_error_deg"] < 0.012
    assert rest["max_abs_force_tracking_N"] < 1e-3
    assert rest["max_abs_force_estimation_N"] < 1e-3
    assert start["min_lam_N"] > 10.0  # it never lifts off, even while the observer starts
    assert np.max(np.abs(r.phi)) <= 1e-9  # constraint drift (Baumgarte, RK4), m
    # the circle was traced: the desired tool point covers a 10 cm diameter on z = 0.2 m
    assert np.ptp(r.x_des) == pytest.approx(0.1, abs=1e-6)
    assert np.ptp(r.y_des) == pytest.approx(0.1, abs=1e-6)
    assert np.max(np.abs(r.z - 0.2)) < 1e-9


def test_spatial_csv_has_the_general_form_columns(panda_run, tmp_path):
    r = panda_run
    r.save(tmp_path / "run")
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        header = next(csv.reader(fh))
    n = 7
    expect = (["t"] + [f"q{j}" for j in range(1, n + 1)] + [f"qd{j}" for j in range(1, n + 1)]
              + [f"qd_hat{j}" for j in range(1, n + 1)] + [f"tau{j}" for j in range(1, n + 1)]
              + ["lam1", "lam_hat1", "lam_des1", "x", "y", "z", "x_des", "y_des", "z_des",
                 "rx", "ry", "rz", "rx_des", "ry_des", "rz_des", "phi1"])
    assert header[:len(expect)] == expect
    table = np.loadtxt(tmp_path / "run" / "timeseries.csv", delimiter=",", skiprows=1, max_rows=5)
    col = {name: i for i, name in enumerate(header)}
    # the hand points down: R = diag(1, -1, -1) up to the yaw, a rotation of pi about an
    # axis in the table's plane
    rot = table[:, [col["rx_des"], col["ry_des"], col["rz_des"]]]
    assert np.allclose(np.linalg.norm(rot, axis=1), np.pi, atol=1e-9)
    assert np.allclose(rot[:, 2], 0.0, atol=1e-9)


def test_ur5_sphere_arc_bounds():
    """Measured: during the arc (0.5-4.5 s) max |lam - lam_des| 0.134 N, max |lam_hat - lam|
    0.19 N, tool point 0.0069 mm, orientation 0.0032 deg with the gains listed in the
    scenario (0.138 N, 0.032 mm, 0.0053 deg with Jdot_phi's curvature term left out;
    tests/test_curvature.py checks the term itself); after it (the force still varying
    until 6 s, then a 0.025 N step of eq. 47's form) 0.18 N and 0.29 N. Bounds about 1.6x."""
    r = simulate(scenarios.load("ur5-sphere-arc"))
    assert r.complete
    arc = metrics.window_metrics(r, 0.5, 4.5)
    late = metrics.window_metrics(r, 4.5, 10.0, last=True)
    assert arc["max_abs_force_tracking_N"] < 0.23
    assert arc["max_abs_force_estimation_N"] < 0.3
    assert arc["max_tip_position_error_mm"] < 0.05
    assert arc["max_abs_orientation_error_deg"] < 0.01
    assert late["max_abs_force_tracking_N"] < 0.3
    assert late["max_abs_force_estimation_N"] < 0.46
    assert np.max(np.abs(r.phi)) <= 1e-9
    # the tool slid over the sphere: its point moved ~26 cm, always on the surface, the
    # tool's z axis along the inward normal (orientation "normal")
    p = np.column_stack([r.x, r.y, r.z])
    centre = np.array([0.45, 0.1, 0.0])
    assert np.linalg.norm(p[-1] - p[0]) > 0.2
    assert np.allclose(np.linalg.norm(p - centre, axis=1), 0.25, atol=1e-9)


def test_spatial_run_figures_draw_the_run(panda_run, tmp_path):
    from sensorless.plots import run_figures, save_figure
    figures = run_figures(panda_run)
    assert set(figures) == {"force", "tool"}
    top = figures["tool"].axes[0]
    desired, actual = top.lines[0], top.lines[1]
    assert np.array_equal(desired.get_xdata(), 1e3 * panda_run.x_des)
    assert np.array_equal(actual.get_ydata(), 1e3 * panda_run.y)
    force = figures["force"].axes[0]
    assert np.array_equal(force.lines[2].get_ydata(), panda_run.lam_hat)
    for name, fig in figures.items():
        assert save_figure(fig, tmp_path / f"{name}.png").stat().st_size > 10_000
