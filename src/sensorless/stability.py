"""Stability check before the first step: the closed loop linearised along the reference path.

The loop, as it runs (the plant with everything the scenario gives it that the model may
lack - its parameters, joint friction, the contact -, the observer, the controller, the
zero-order hold of the torque and the RK4 plant steps), is the map x_k -> x_{k+1} of one
control period, x the loop's whole state: the plant's q and qd, the observer's and the
controller's state arrays (p_hat and dF for the paper's controller) and the torque
applied over the last period (the oracle reads it). `check` evaluates that map with the
compiled loop itself (`loop.closed_loop` run for one period from a state written into its
arrays: the kernels of the run, no second derivation, no extra compilation) and
differentiates it by central differences at `points` instants of the reference path.

At each instant t_k the loop is first settled, for SETTLE_TIME (1 s) with the reference held
at its pose q_des(t_k) (zero velocity, the force lam_des(t_k)), from the state the run's
builders give at that pose: the linearisation is at the loop's equilibrium at rest on the
path's pose. A = dx_{k+1}/dx_k there; its eigenvalues mu give each mode's growth rate
ln abs(mu) / T (1/s) and frequency arg(mu) / (2 pi T) (Hz). The modes in which the
parameter estimates are conserved (eq. 32 moves p_hat only along Gamma^-1 Y^T, rank <= n:
the others stay exactly, eigenvalue 1) are split off exactly (`_conserved`) and counted
as `neutral`. The loop is declared unstable where a mode grows faster than GROWTH_TOL.

What the linearisation leaves out: sensing (the check samples the exact q: quantisation
and noise have no derivative, the delay of `sensing.delay_periods` is not modelled),
drive saturation and quantisation (their slopes at rest), the plant in MuJoCo (the check
linearises the builtin plant with the same physical settings), and how the loop behaves
far from rest (large errors, adaptation that drifts over seconds). A loop whose state
holds more than MAX_STATES numbers (online identification on an arm in 3-D) is not
linearised: its Report says so (`checked` False, `not_checked` the reason), `simulate()`
runs it with a one-line warning, and `sensorless check` prints the reason (exit 0).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .errors import SensorlessError

SETTLE_TIME = 1.0  # s: the GPI's error decays in 0.15 s, the force integral and the groove's
# two contacts take longer (settled 0.15 s, panda-groove showed a spurious +8 1/s mode)
POINTS = 5  # instants along the reference path
GROWTH_TOL = 0.1  # 1/s: modes growing slower (e-fold in > 10 s) count as not unstable
# (the identification of paper-realistic-identified has a +0.098 1/s mode at rest: its run completes)
NEUTRAL_TOL = 1e-3  # 1/s: modes this close to abs(mu) = 1 are reported as neutral
STEP = 1e-6  # relative central-difference step (truncation ~1e-12, round-off ~1e-10)
CONSERVED_TOL = 1e-9  # singular values of (p_hat rows of A - I) below this: conserved
DEAD_BEAT = 1e-9  # abs(mu) below this: a state the next period overwrites (not a mode)
# the largest loop state linearised: 2 N period runs and an N x N eigenproblem (N = 1000:
# about 1 s); online identification's information matrix on an arm in 3-D holds ~1e4
# numbers (hours and gigabytes), so such a loop is reported as not checked
MAX_STATES = 1000
JOINT_SHARE = 0.3  # a joint is named in a mode whose q-component is >= this share of the largest


class StabilityNotChecked(UserWarning):
    """The loop was too large for the stability check and runs unchecked."""


class UnstableError(SensorlessError):
    """The stability check found a growing mode; the message is one line naming it."""

    def __init__(self, report: "Report"):
        self.report = report
        super().__init__(report.refusal())


@dataclass(frozen=True)
class Mode:
    """One eigenvalue of the period map: growth rate (1/s, > 0 grows), frequency (Hz),
    the joints it moves most, and the share of it in the plant / observer / controller."""

    rate: float
    frequency: float
    modulus: float
    joints: tuple
    where: str

    def describe(self) -> str:
        joints = ", ".join(str(j + 1) for j in self.joints) or "none"
        return (f"{self.rate:+.3g} 1/s, {self.frequency:.3g} Hz, joints {joints} "
                f"({self.where})")


@dataclass(frozen=True)
class PointResult:
    t: float
    spectral_radius: float  # over the modes that are not conserved
    growing: Mode  # the fastest-growing (or slowest-decaying) mode
    fastest: Mode  # the fastest-decaying mode
    neutral: int  # conserved modes (parameter directions eq. 32 does not move) + |mu| ~ 1
    size: int  # state dimension
    settled: bool  # the settling run stayed finite


@dataclass(frozen=True)
class Report:
    scenario: str
    control_period: float
    points: tuple  # PointResult per instant
    seconds: float  # wall time of the check (linearisation and eigenvalues)
    not_checked: str = ""  # why the loop was not linearised ("" if it was)

    @property
    def checked(self) -> bool:
        return not self.not_checked

    @property
    def worst(self) -> PointResult:
        return max(self.points, key=lambda p: p.growing.rate)

    @property
    def stable(self) -> bool:
        """Not found unstable (True too for a loop that was `not_checked`)."""
        return all(p.settled and p.growing.rate <= GROWTH_TOL for p in self.points)

    def refusal(self) -> str:
        w = self.worst
        m = w.growing
        joints = ", ".join(str(j + 1) for j in m.joints) or "none"
        return (f"stability check: the loop of '{self.scenario}' is unstable at t = {w.t:.3f} s: "
                f"a mode growing at {m.rate:+.3g} 1/s ({m.frequency:.3g} Hz) in joints {joints} "
                f"({m.where}; spectral radius {w.spectral_radius:.6f} per {self.control_period:g} s"
                f" period); `sensorless check` shows the modes, --no-check (check=False) runs "
                f"anyway")

    def table(self) -> str:
        if not self.checked:
            return f"not checked: {self.not_checked}"
        head = (f"{'t s':>7}  {'radius':>9}  {'growing/slowest mode':<44}  "
                f"{'fastest mode':<44}  {'neutral':>7}")
        lines = [head]
        for p in self.points:
            lines.append(f"{p.t:7.3f}  {p.spectral_radius:9.6f}  {p.growing.describe():<44}  "
                         f"{p.fastest.describe():<44}  {p.neutral:7d}"
                         + ("" if p.settled else "  (diverged while settling)"))
        verdict = ("stable" if self.stable else "UNSTABLE") + (
            f": largest growth rate {self.worst.growing.rate:+.3g} 1/s "
            f"(unstable above {GROWTH_TOL:g} 1/s); {len(self.points)} points, "
            f"{self.points[0].size} states, {self.seconds:.2f} s")
        return "\n".join(lines + [verdict])

    def as_dict(self) -> dict:
        return {"scenario": self.scenario, "control_period": self.control_period,
                "stable": self.stable, "checked": self.checked,
                "not_checked": self.not_checked, "growth_tolerance": GROWTH_TOL, "seconds": self.seconds,
                "points": [dataclasses.asdict(p) for p in self.points]}


def _state_arrays(args):
    """The loop's state arrays in a fixed order, with a label per array: the plant's q, qd,
    the torque applied over the last period, and every array of the observer's and the
    controller's bundles that is neither parameters nor scratch ('params', 'work')."""
    arrays = [("plant", args.plant.q), ("plant", args.plant.qd),
              ("plant", args.scratch.tau_applied)]

    def collect(label, bundle):
        for name in bundle._fields:
            value = getattr(bundle, name)
            if isinstance(value, tuple) and hasattr(value, "_fields"):
                collect(label, value)
            elif (isinstance(value, np.ndarray) and name not in ("params", "work")
                  and value.flags.writeable and value.dtype == np.float64):
                arrays.append((label, value))

    collect("observer", args.observer)
    collect("controller", args.controller)
    return arrays


def _frozen_references(refs, k, n_steps):
    """The reference held at sample k for n_steps instants (zero velocity and acceleration),
    with the run's arrays' types (shape, layout, writeability: the same compiled loop)."""
    def held(a, zero=False):
        out = np.repeat(a[k:k + 1], n_steps, axis=0)
        if zero:
            out[...] = 0.0
        out = np.ascontiguousarray(out)
        out.flags.writeable = a.flags.writeable
        return out

    return dataclasses.replace(refs, t=refs.t[k] + np.arange(n_steps) * 0.0,
                               q_des=held(refs.q_des), qd_des=held(refs.qd_des, True),
                               qdd_des=held(refs.qdd_des, True), x_des=held(refs.x_des),
                               lam_des=held(refs.lam_des))


def _ideal_sensing(sensing):
    """The sensing group with no delay, noise or quantisation (same arrays' types)."""
    return type(sensing)(np.zeros_like(sensing.params), sensing.buffer.copy())


class _PeriodMap:
    """x -> x after one control period of the compiled loop, x the loop's state vector."""

    def __init__(self, args):
        from .loop import closed_loop

        self._run = closed_loop
        self.args = args
        self.arrays = _state_arrays(args)
        self.sizes = [a.size for _, a in self.arrays]
        self.labels = np.concatenate([[label] * a.size for label, a in self.arrays])
        self.size = int(sum(self.sizes))
        offsets = np.concatenate([[0], np.cumsum(self.sizes)])
        self._views = [(a.reshape(-1), int(o), int(o) + a.size)
                       for (_, a), o in zip(self.arrays, offsets)]
        self._x = np.empty(self.size)

    def get(self) -> np.ndarray:
        x = self._x
        for flat, a, b in self._views:
            x[a:b] = flat
        return x.copy()

    def put(self, x):
        for flat, a, b in self._views:
            flat[:] = x[a:b]

    def __call__(self, x, args=None):
        self.put(x)
        n_done, status, _ = self._run(self.args if args is None else args)
        return self.get(), status


def _conserved(A, rows, tol=CONSERVED_TOL):
    """Orthonormal basis B (N x r) of the subspace on which A acts once the linear
    functionals of the state that A conserves exactly (w^T A = w^T, w supported on `rows`:
    the parameter estimates) are split off, and their number. ker(W^T) is A-invariant and
    A is the identity on the quotient, so eig(A) = eig(B^T A B) + {1} x (number conserved).
    ker(W^T) is spanned by the other coordinates and the range of (A - I)[rows] (rank <= n
    for eq. 32), found by pivoted Gram-Schmidt over its columns (vectors below tol are in
    no direction: round-off of the differences)."""
    if len(rows) == 0:
        return np.zeros((0, 0)), 0
    D = A[rows, :].copy()
    D[np.arange(len(rows)), rows] -= 1.0
    basis = np.zeros((len(rows), 0))
    for j in np.argsort(-np.linalg.norm(D, axis=0)):
        v = D[:, j]
        for _ in range(2):  # twice: orthogonal to round-off
            v = v - basis @ (basis.T @ v)
        size = np.linalg.norm(v)
        if size < tol:
            if np.linalg.norm(D[:, j]) < tol:
                break  # the columns are sorted: the rest are smaller still
            continue
        basis = np.hstack([basis, (v / size)[:, None]])
        if basis.shape[1] == len(rows):
            break
    return basis, len(rows) - basis.shape[1]


def _restricted(A, rows, basis):
    """B^T A B for B = [the coordinates not in rows; `basis` on rows] (`_conserved`),
    by blocks (B is mostly the identity), and a function mapping its eigenvectors back."""
    N = A.shape[0]
    others = np.setdiff1d(np.arange(N), rows)
    A_oo = A[np.ix_(others, others)]
    A_op = A[np.ix_(others, rows)] @ basis
    A_po = basis.T @ A[np.ix_(rows, others)]
    A_pp = basis.T @ (A[np.ix_(rows, rows)] @ basis)
    reduced = np.block([[A_oo, A_op], [A_po, A_pp]])

    def back(vectors):
        full = np.zeros((N, vectors.shape[1]), vectors.dtype)
        full[others] = vectors[:len(others)]
        full[rows] = basis @ vectors[len(others):]
        return full

    return reduced, back


def _mode(mu, vector, labels, n, T) -> Mode:
    rate = math.log(max(abs(mu), 1e-300)) / T
    frequency = abs(math.atan2(mu.imag, mu.real)) / (2 * math.pi * T)
    q_part = np.abs(vector[:n])
    joints = tuple(int(j) for j in np.flatnonzero(q_part >= JOINT_SHARE * q_part.max())) \
        if q_part.max() > 0 else ()
    weight = {}
    for label in ("plant", "observer", "controller"):
        weight[label] = float(np.sum(np.abs(vector[labels == label]) ** 2))
    total = sum(weight.values()) or 1.0
    where = ", ".join(f"{k} {v / total:.0%}" for k, v in weight.items() if v / total >= 0.1)
    return Mode(rate, frequency, float(abs(mu)), joints, where)


def linearise(prep, k, settle_time=SETTLE_TIME):
    """(A, period map, settled) of the loop of `prep` at sample k of its reference path."""
    from .simulate import loop_arguments

    sc = prep.scenario
    T = sc.control_period
    settle = max(1, int(round(settle_time / T)))
    held = dataclasses.replace(prep, references=_frozen_references(prep.references, k, settle))
    args = loop_arguments(held, keep=False)
    # the run's bounds on speed and force (plant.max_joint_speed, max_force) are limits a
    # run is stopped at, not dynamics: lifted here, so that settling is not cut short
    args = args._replace(sensing=_ideal_sensing(args.sensing),
                         plant=args.plant._replace(change_step=0 if k >= prep.change_step
                                                   else args.plant.change_step + 10 ** 9,
                                                   max_joint_speed=math.inf, max_force=math.inf))
    period = _PeriodMap(args)
    if period.size > MAX_STATES:
        raise _TooLarge(period.size)
    x0 = period.get()
    _, status = period(x0)  # settle at rest on the pose
    x_eq = period.get()
    settled = status == 0 and bool(np.all(np.isfinite(x_eq)))
    if not settled:
        x_eq = x0
    single = _frozen_references(prep.references, k, 1)
    one = args._replace(references=type(args.references)(
        single.q_des, single.qd_des, single.qdd_des, single.lam_des, single.x_des))
    N = period.size
    A = np.empty((N, N))
    steps = STEP * (1.0 + np.abs(x_eq))
    for i in range(N):
        x = x_eq.copy()
        x[i] += steps[i]
        plus, _ = period(x, one)
        x[i] = x_eq[i] - steps[i]
        minus, _ = period(x, one)
        A[:, i] = (plus - minus) / (2.0 * steps[i])
    return A, period, settled


class _TooLarge(Exception):
    """The loop's state is larger than MAX_STATES (its size is the argument)."""


def _analyse(A, period, n, T, t, settled, n_params) -> PointResult:
    labels = period.labels
    # the controller's p_hat: its first n_params entries (every controller keeps it there)
    start = int(np.flatnonzero(labels == "controller")[0]) if np.any(labels == "controller") else 0
    rows = np.arange(start, start + n_params) if np.any(labels == "controller") else np.arange(0)
    if not np.all(np.isfinite(A)):
        bad = Mode(math.inf, 0.0, math.inf, (), "non-finite linearisation")
        return PointResult(t, math.inf, bad, bad, 0, period.size, False)
    basis, conserved = _conserved(A, rows)
    reduced, back = _restricted(A, rows, basis)
    mus, vectors = np.linalg.eig(reduced)
    rates = np.log(np.maximum(np.abs(mus), 1e-300)) / T
    neutral = np.abs(rates) < NEUTRAL_TOL
    live = np.flatnonzero(~neutral) if np.any(~neutral) else np.arange(len(mus))
    grow = live[np.argmax(rates[live])]
    # the fastest decaying mode that moves at all (states a period overwrites, such as the
    # torque applied, have mu = 0 exactly)
    moving = live[np.abs(mus[live]) > DEAD_BEAT] if np.any(np.abs(mus[live]) > DEAD_BEAT) else live
    fast = moving[np.argmin(rates[moving])]
    return PointResult(
        t=float(t), spectral_radius=float(np.max(np.abs(mus[live]))),
        growing=_mode(mus[grow], back(vectors[:, [grow]])[:, 0], labels, n, T),
        fastest=_mode(mus[fast], back(vectors[:, [fast]])[:, 0], labels, n, T),
        neutral=int(conserved + np.sum(neutral)), size=period.size, settled=settled)


def check_prepared(prep, points=POINTS) -> Report:
    """The check of a prepared scenario (`simulate.prepare`) at `points` instants spread
    over its reference path (the first at t = 0)."""
    start = time.perf_counter()
    T = prep.scenario.control_period
    n_steps = len(prep.t)
    task = prep.scenario.task
    moving = getattr(task, "duration", None) if task is not None else None
    end = n_steps - 1 if moving is None else min(n_steps - 1, int(round(moving / T)))
    ks = np.unique(np.linspace(0, end, max(1, points)).round().astype(int))
    results = []
    for k in ks:
        try:
            A, period, settled = linearise(prep, int(k))
        except _TooLarge as exc:
            why = (f"the loop's state holds {exc.args[0]} numbers, more than the {MAX_STATES} "
                   "the check linearises (online identification on an arm in 3-D); the run "
                   "is not checked")
            return Report(prep.scenario.name, T, (), time.perf_counter() - start, why)
        results.append(_analyse(A, period, prep.robot.n, T, prep.t[k], settled,
                                len(prep.robot.p_nominal)))
    return Report(prep.scenario.name, T, tuple(results), time.perf_counter() - start)


# The verdicts of the last few scenarios checked (a frozen, hashable Scenario): simulate()
# of the same scenario again does not repeat the check.
_VERDICTS: OrderedDict = OrderedDict()
_VERDICTS_SIZE = 64
_LOCK = threading.Lock()


def check(scenario, points=POINTS) -> Report:
    """The stability check of `scenario` (module docstring); a Report (`.stable`, `.table()`,
    `.refusal()`)."""
    from .simulate import prepare

    try:
        with _LOCK:
            report = _VERDICTS[(scenario, points)]
            _VERDICTS.move_to_end((scenario, points))
        return report
    except (KeyError, TypeError):
        pass
    report = check_prepared(prepare(scenario), points)
    try:
        with _LOCK:
            _VERDICTS[(scenario, points)] = report
            while len(_VERDICTS) > _VERDICTS_SIZE:
                _VERDICTS.popitem(last=False)
    except TypeError:  # an unhashable field (a list from hand-made config): not kept
        pass
    return report


def require_stable(scenario, points=POINTS) -> Report:
    """`check`, raising UnstableError (one line) if the loop is unstable."""
    report = check(scenario, points)
    if not report.stable:
        raise UnstableError(report)
    if not report.checked:
        import warnings

        warnings.warn(f"stability check of '{report.scenario}': {report.not_checked}",
                      StabilityNotChecked, stacklevel=3)
    return report
