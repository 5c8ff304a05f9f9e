"""Gains designed from the arm's own model at the start pose and the control period T.

Every gain of the GPI observer and of the paper's controller family (adaptive-hybrid,
fixed-parameter, sliding-mode, gpi-rejection) may be left out of a scenario; `resolve`
fills in what is missing when the scenario is prepared, so that the prepared scenario (and
a saved run's scenario.toml) states every gain the loop ran with. The rule
(docs/spatial.md, "Gains designed from the model and the period"):

    omega0   = OBSERVER_RATE / T          GPI poles, all at -omega0 (100 rad/s at 1 kHz), or
               NOISY_OBSERVER_RATE / T    (50 rad/s) where the scenario's encoders are noisy
                                          or quantised ([sensing])
    K_d      = (DAMPING_RATE / T) H(q_0)  the s-dynamics H s' = -K_d s decay at the same
                                          rate kappa = DAMPING_RATE / T in every direction
                                          of H (50 1/s at 1 kHz), a matrix
    L        = POSITION_RATE / T          per joint (20 1/s at 1 kHz)
    Gamma^-1_c = gamma / |Y_c|^2          per parameter: |Y_c|^2 the mean square of the
                                          regressor's column c along the reference path
                                          (Y(q_des, qd_des, qd_des, qdd_des)); gamma such
                                          that the adaptation's integral action, the
                                          largest eigenvalue of H(q_0)^-1 Y Gamma^-1 Y^T,
                                          is (ADAPTATION_SHARE kappa)^2; columns below
                                          UNEXCITED of the largest are not adapted

q_0 is the reference's first pose and H the controller's model (its believed parameters).
The rates are fractions of the forward-Euler bound 2 / T of a first-order loop: omega0 T =
0.1 (1/20 of it; the GPI's forward-Euler error dynamics have spectral radius 0.90 there),
kappa T = 0.05 (1/40), L T = 0.02: the controller's s-dynamics are slower than the observer
that feeds them their velocity, and the adaptation (rate kappa / 12.5) is slower than both.
omega0 T = 0.1 rather than 0.05: the observer starts from lam_hat = 0 under a pressing arm,
and on a light wrist (the xArm7's) that start-up transient, which the observer's rate
bounds, still held 1.06 N at 0.5 s with 0.05 (0.063 N with 0.1; every per-arm circle
5-16x better, docs/spatial.md). With noisy or quantised encoders a faster observer passes
more of their noise into lam_hat (the Panda's and the UR5's force estimate 5-6x noisier
at 0.1 than at 0.05 with the paper-realistic encoders), so the rule keeps 0.05 there. Measured on the Panda's circle with drive armature 0.1 kg m^2 and damping
1 N m s/rad the model lacks (docs/spatial.md): kappa T = 0.025 tracked the force to 0.55 N
with the adaptation at 0.08 kappa and to 2.7 N at 0.25 kappa; 0.05 with 0.08 to 0.43 N. The paper's arm (the A465) keeps the paper's
own gains (spec §8) where a scenario leaves them out.

Scalars: one number wherever a per-joint or per-parameter list is allowed stands for that
value on every joint / parameter (expanded here).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

OBSERVER_RATE = 0.1  # omega0 T with exact joint angles
NOISY_OBSERVER_RATE = 0.05  # omega0 T where [sensing] adds noise or quantisation
DAMPING_RATE = 0.05  # kappa T, kappa the rate of the s-dynamics in every direction of H
POSITION_RATE = 0.02  # L T
ADAPTATION_SHARE = 0.08  # sqrt of the adaptation's largest rate^2, as a share of kappa
UNEXCITED = 1e-6  # a regressor column below this share of the largest (mean square) is not adapted
PATH_SAMPLES = 25  # poses of the reference at which the regressor columns are measured


@dataclass(frozen=True)
class Design:
    """The designed gains of one arm at one start pose and period, with the rates they
    give (`rates`: the s-dynamics' rate in H's directions, 1/s, smallest and largest)."""

    omega0: float
    K_d: np.ndarray  # (n, n)
    L: np.ndarray  # (n,)
    Gamma_inv: np.ndarray  # (n_params,)
    kappa: float
    adaptation_rate: float  # sqrt of the largest eigenvalue of H^-1 Y Gamma^-1 Y^T, 1/s


def is_paper_arm(robot) -> bool:
    """The A465 of the paper, whose omitted gains are spec §8's."""
    from .robots.crs_a465 import CRSA465
    return isinstance(robot, CRSA465)


def exact_samples(sensing) -> bool:
    """Whether the encoders of `sensing` (a SensingConfig, None = ideal) deliver the joint
    angles without noise or quantisation (a delay alone adds neither)."""
    if sensing is None:
        return True
    return not (np.any(np.asarray(sensing.noise_std_deg, float) > 0)
                or np.any(np.asarray(sensing.counts_per_rev, float) > 0))


def default_omega0(robot, control_period, sensing=None) -> float:
    """The GPI's designed omega0: the paper's 50 rad/s on the A465, else OBSERVER_RATE / T
    with exact samples and NOISY_OBSERVER_RATE / T with noisy or quantised ones
    (`sensing`: the scenario's SensingConfig; None = exact)."""
    if is_paper_arm(robot):
        return 50.0
    rate = OBSERVER_RATE if exact_samples(sensing) else NOISY_OBSERVER_RATE
    return rate / float(control_period)


def path_samples(references, count=PATH_SAMPLES, until=None):
    """Indices of `count` samples spread over the reference (its first and last included),
    or over its first `until` seconds (the motion: a run's rest after it adds nothing)."""
    n_steps = len(references.q_des)
    if until is not None:
        t = np.asarray(references.t)
        n_steps = max(1, int(np.searchsorted(t, t[0] + until, side="right")))
    return np.unique(np.linspace(0, n_steps - 1, min(count, n_steps)).round().astype(int))


def motion_time(scenario):
    """How long the reference moves (s): the task's or the planar trajectory's duration."""
    task = scenario.task if scenario.task is not None else scenario.trajectory
    return getattr(task, "duration", None)


def column_sizes(robot, references, until=None) -> np.ndarray:
    """Mean square of each regressor column along the reference path, Y(q_des, qd_des,
    qd_des, qdd_des): the torque per unit of each parameter that the motion asks for."""
    idx = path_samples(references, until=until)
    Ys = np.array([robot.Y(references.q_des[k], references.qd_des[k], references.qd_des[k],
                           references.qdd_des[k]) for k in idx])  # (samples, n, n_p)
    return np.mean(Ys ** 2, axis=(0, 1)) * robot.n, Ys


def design(robot, references, p_model, control_period, until=None) -> Design:
    """The designed gains of `robot` for the path `references` (q_des[0] the start pose,
    moving for its first `until` seconds) with model parameters p_model at control period
    T (rule: module docstring)."""
    T = float(control_period)
    q0 = references.q_des[0]
    H0 = robot.H(q0, p_model)
    kappa = DAMPING_RATE / T
    K_d = kappa * 0.5 * (H0 + H0.T)
    omega0 = OBSERVER_RATE / T
    L = np.full(robot.n, POSITION_RATE / T)
    sizes, Ys = column_sizes(robot, references, until)
    excited = sizes > UNEXCITED * np.max(sizes) if np.max(sizes) > 0 else np.zeros_like(sizes, bool)
    weights = np.where(excited, 1.0 / np.where(excited, sizes, 1.0), 0.0)
    # the adaptation's integral action Y Gamma^-1 Y^T, mean over the path, against H(q0)
    M = np.einsum("kic,c,kjc->ij", Ys, weights, Ys) / len(Ys)
    L_chol = np.linalg.cholesky(H0)
    A = np.linalg.solve(L_chol, np.linalg.solve(L_chol, M).T)  # L^-1 M L^-T
    largest = float(np.max(np.linalg.eigvalsh(0.5 * (A + A.T))))
    target = (ADAPTATION_SHARE * kappa) ** 2
    gamma = target / largest if largest > 0 else 0.0
    return Design(omega0=omega0, K_d=K_d, L=L, Gamma_inv=gamma * weights, kappa=kappa,
                  adaptation_rate=float(np.sqrt(target)) if largest > 0 else 0.0)


def _expanded(value, size, field):
    """A scalar gain as `size` copies; a list as a tuple (its length checked at build)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (float(value),) * size
    return value


def resolve(scenario, robot, references, p_model, designed=None):
    """`scenario` with its omitted observer and controller gains designed (`design`) and
    its scalar gains expanded; unchanged (the same object) if there is nothing to fill in.
    designed: a callable giving the Design (a cached one), else it is computed here."""
    from .controllers.adaptive_hybrid import (AdaptiveHybridGains, PAPER_GAMMA_INV, PAPER_K_D,
                                              PAPER_L)
    from .observers.gpi import GPIConfig

    obs, ctrl = scenario.observer, scenario.controller
    n, n_p = robot.n, len(robot.p_nominal)
    paper = is_paper_arm(robot)
    needs = ((isinstance(obs, GPIConfig) and obs.omega0 is None)
             or (isinstance(ctrl, AdaptiveHybridGains)
                 and any(getattr(ctrl, f) is None or isinstance(getattr(ctrl, f), float)
                         for f in ("K_d", "L", "Gamma_inv"))))
    if not needs:
        return scenario
    if paper:
        made = None
    elif designed is not None:
        made = designed()
    else:
        made = design(robot, references, p_model, scenario.control_period,
                      motion_time(scenario))
    if isinstance(obs, GPIConfig) and obs.omega0 is None:
        obs = dataclasses.replace(obs, omega0=default_omega0(robot, scenario.control_period,
                                                             getattr(scenario, "sensing", None)))
    if isinstance(ctrl, AdaptiveHybridGains):
        defaults = ({"K_d": PAPER_K_D, "L": PAPER_L, "Gamma_inv": PAPER_GAMMA_INV} if paper else
                    {"K_d": tuple(map(tuple, made.K_d.tolist())), "L": tuple(made.L.tolist()),
                     "Gamma_inv": tuple(made.Gamma_inv.tolist())})
        sizes = {"K_d": n, "L": n, "Gamma_inv": n_p}
        changes = {}
        for name in ("K_d", "L", "Gamma_inv"):
            value = getattr(ctrl, name)
            if value is None:
                changes[name] = defaults[name]
            elif isinstance(value, float):
                changes[name] = _expanded(value, sizes[name], f"controller.{name}")
        if changes:
            ctrl = dataclasses.replace(ctrl, **changes)
    try:
        return dataclasses.replace(scenario, observer=obs, controller=ctrl)
    except ConfigError:  # pragma: no cover - the designed values pass the classes' checks
        raise
