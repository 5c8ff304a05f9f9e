"""The stability check (sensorless.stability): its verdict and growth rate against the
simulation of the same loop, the parameter directions it splits off, the refusal, the CLI."""

import dataclasses

import numpy as np
import pytest

from sensorless import scenarios, stability
from sensorless.cli import main
from sensorless.simulate import prepare, simulate

# The A465 of paper-fig2-3 with joint 3's damping gain 30x the paper's: K_d,3 T / H_33
# beyond the discrete bound 2 of the s-dynamics at the 1 ms period (H_33 = 0.023 kg m^2).
FAST = (20.0, 10.0, 60.0)


@pytest.fixture(scope="module")
def paper():
    return dataclasses.replace(scenarios.load("paper-fig2-3"), duration=1.0)


@pytest.fixture(scope="module")
def fast(paper):
    return dataclasses.replace(paper, controller=dataclasses.replace(paper.controller, K_d=FAST))


@pytest.fixture(scope="module")
def fast_report(fast):
    return stability.check(fast)


def test_the_papers_loop_is_stable_with_its_parameter_directions_split_off(paper):
    """paper-fig2-3: every mode decays; of the 15 parameter estimates, eq. (32) moves only
    the 3 directions Gamma^-1 Y^T spans (rank <= n), the other 12 are conserved (exact
    eigenvalue 1, split off and counted as neutral)."""
    report = stability.check(paper)
    assert report.stable
    for point in report.points:
        assert point.growing.rate < 0.0 and point.settled
        assert point.neutral >= 12
        assert point.spectral_radius < 1.0


def test_a_gain_beyond_the_discrete_bound_is_predicted_and_diverges(fast, fast_report):
    """The check names joint 3 and a growth rate; the simulation diverges at once, its
    joint 3 speed growing at the rate predicted at t = 0 (least-squares slope of log
    abs(qd_3) over the last two thirds of the samples before the divergence, within 10 %:
    the start-up transient and the loop's nonlinearity near plant.max_joint_speed)."""
    assert not fast_report.stable
    mode = fast_report.points[0].growing
    assert mode.joints == (2,) and mode.rate > 100.0
    assert mode.frequency == pytest.approx(500.0)  # a real negative eigenvalue: Nyquist
    with pytest.raises(stability.UnstableError, match=r"growing at \+.* in joints 3 "):
        simulate(fast, check=True)
    run = simulate(fast, check=False)
    assert not run.complete and "qd3" in run.status
    speed = np.abs(run.qd[:, 2])
    k = np.arange(len(speed) // 3, len(speed) - 1)
    slope = np.polyfit(run.t[k], np.log(speed[k]), 1)[0]
    assert slope == pytest.approx(mode.rate, rel=0.10)


def test_the_refusal_is_one_line(fast_report):
    line = fast_report.refusal()
    assert "\n" not in line and "--no-check" in line and "joints" in line


def test_check_command_exit_status(fast, tmp_path, capsys):
    """`sensorless check` prints its table and exits 0 (stable) or 3 (unstable); `run`
    refuses an unstable loop with exit 3 and writes nothing; --no-check runs it."""
    assert main(["check", "paper-fig2-3", "--set", "duration=1.0", "--points", "2"]) == 0
    assert "stable" in capsys.readouterr().out
    override = "controller.K_d=[20.0, 10.0, 60.0]"
    assert main(["check", "paper-fig2-3", "--set", "duration=1.0", "--set", override]) == 3
    out = tmp_path / "run"
    assert main(["run", "paper-fig2-3", "--set", "duration=1.0", "--set", override,
                 "--out", str(out), "--no-plots", "-q", "--check"]) == 3
    assert "stability check" in capsys.readouterr().err and not out.exists()
    assert main(["run", "paper-fig2-3", "--set", "duration=1.0", "--set", override,
                 "--out", str(out), "--no-plots", "-q", "--no-check"]) == 3  # it diverges
    assert (out / "PARTIAL").exists()


@pytest.mark.parametrize("K_d3, armature, damping", [
    (2.0, 0.0, 0.0), (2.0, 0.1, 1.0), (60.0, 0.0, 0.0), (60.0, 0.0, 1.0), (60.0, 0.1, 0.0),
    (60.0, 0.02, 0.5)])
def test_the_verdict_agrees_with_the_simulation(paper, K_d3, armature, damping):
    """A small version of benchmarks/stability_study.py on the A465: joint 3's damping gain
    at the paper's value or beyond the discrete bound of the model's inertia, on plants with
    drive armature and damping the model lacks (armature raises the true inertia, and so
    the bound: K_d,3 = 60 is stable on 0.1 kg m^2 more). Stable <=> the 1 s run completes."""
    sc = dataclasses.replace(
        paper, controller=dataclasses.replace(paper.controller, K_d=(20.0, 10.0, K_d3)),
        plant=dataclasses.replace(paper.plant, unmodelled=dataclasses.replace(
            paper.plant.unmodelled, armature=armature, damping=damping)))
    report = stability.check(sc)
    assert report.stable == simulate(sc, check=False).complete


# The A465 of paper-fig2-3 with K_d x 6 and a stiffer force gain (a point of the tuning
# search): a 6 Hz observer mode grows at the poses the tool passes at t = 2.0-2.8 s.
TRANSIENT = dict(K_d=(120.5, 60.25, 12.05), L=(9.338,) * 3, eta=0.1926, mu=6.306)


def test_a_mode_the_path_passes_through_is_not_a_divergence():
    """The loop held at the poses of t ~ 2.3 s grows (linearised +1.8 1/s at 6 Hz; confirmed
    in the nonlinear loop held there, measured +0.64 1/s); the path passes them in under
    1 s, so the errors' amplification stays far below the 1e4 of a divergence (measured
    1.6x) and the check passes the loop, which the check at rest alone refused; the 10 s
    run completes with its joint error at rest not growing (the study's criterion:
    9-10 s not above 1.35x of 6-7 s)."""
    paper = scenarios.load("paper-fig2-3")
    sc = dataclasses.replace(paper, controller=dataclasses.replace(paper.controller, **TRANSIENT))
    report = stability.check(sc)
    grows = [p for p in report.points if p.confirmed]
    assert grows and all(1.7 < p.t < 3.0 and 0.1 < p.rate < 20.0 for p in grows)
    assert not any(p.at_rest for p in grows)
    assert 1.0 < np.exp(report.growth) < stability.AMPLIFICATION
    assert report.stable
    run = simulate(sc)  # checked (the verdict above, kept), then run
    assert run.complete
    error = np.max(np.abs(run.q - run.q_des), axis=1)
    assert error[run.t >= 9.0].max() <= 1.35 * error[(run.t >= 6.0) & (run.t < 7.0)].max()


def test_rest_is_where_the_reference_stops():
    # paper-fig2-3's pose stops at 5 s and its force at 6 s (eq. 47's step to 60 N):
    # the last instant is the rest, judged by its rate; a circle's end is rest too,
    # although its differentiated velocity keeps ~4e-12 rad/s of round-off
    prep = prepare(scenarios.load("paper-fig2-3"))
    assert stability.rest_start(prep.references) * 1e-3 == pytest.approx(6.001, abs=1e-3)
    report = stability.check(dataclasses.replace(scenarios.load("paper-fig2-3"), duration=8.0))
    assert report.points[-1].at_rest and not any(p.at_rest for p in report.points[:-1])
