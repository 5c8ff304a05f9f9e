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

At each instant t_k the loop is run along the run's own reference up to t_k (the start-up,
adaptation and force integral as the run makes them) and then held at the pose q_des(t_k)
(zero velocity, the force lam_des(t_k)) for SETTLE_TIME, and linearised there:
A = dx_{k+1}/dx_k; its eigenvalues mu give each mode's growth rate ln abs(mu) / T (1/s)
and frequency arg(mu) / (2 pi T) (Hz). The modes in which the parameter estimates are
conserved (eq. 32 moves p_hat only along Gamma^-1 Y^T, rank <= n: the others stay exactly,
eigenvalue 1) are split off exactly (`_conserved`) and counted as `neutral`. A mode growing
faster than GROWTH_TOL is confirmed in the nonlinear loop held at the pose (`_confirm`):
it counts at the slower of its linear rate and the loop's, and not where the loop bounds
it. The loop is unstable (`Report.verdict`) where a confirmed mode grows faster than
GROWTH_TOL at the pose the reference rests at, or where the errors' amplification along
the moving path (the integral of the positive rates over the instants, `Report.growth`)
exceeds AMPLIFICATION; instants around growing modes are refined (MIN_SPACING,
MAX_POINTS).

What the linearisation leaves out: sensing (the check samples the exact q: quantisation
and noise have no derivative, the delay of `sensing.delay_periods` is not modelled),
drive quantisation, the plant in MuJoCo (the check linearises the builtin plant with the
same physical settings), and how fast the path moves against the modes (the rates are
frozen-instant rates, integrated). A loop whose state
holds more than MAX_STATES numbers (online identification on an arm in 3-D; a task of
phases, whose controller state holds its per-step trace) is not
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

SETTLE_TIME = 0.3  # s: held at the pose after reaching it along the path: the arrival's
# velocity and the GPI's error decay (0.15 s at omega0 = 50); longer, a loop that grows at
# the pose (a few 1/s) has left it by the end of settling and is linearised far from rest
POINTS = 9  # instants along the reference path (more where a growing mode needs them)
MAX_POINTS = 25  # at most this many instants after refinement
MIN_SPACING = 0.2  # s: growing stretches of a moving path are refined down to this spacing
AMPLIFICATION = 1e4  # the largest growth of an error over the moving part of the path
# that is not a divergence, exp(integral of the positive growth rates along it): an error
# of a start-up's size (1e-4 rad) grown to a divergence's (1 rad); a loop that passes a
# stretch of poses where it grows by less returns to its path (paper-fig2-3 with K_d x 3
# grows ~100x over 1.4 s about t = 2.5 s, a 6 Hz observer mode, and completes at 3e-5 rad)
CONFIRM_SIZE = 1e-4  # rad: the perturbation along a growing mode that the nonlinear loop
# is run from to confirm the mode (10x the 1e-5 rad errors of a settled loop's q)
CONFIRM_GROWTH = 1e4  # the confirmation runs for 1.5x the time the linear mode takes to
# grow this much (to the state's own scale): long enough for a limit cycle to saturate (a
# sliding-mode law chatters with qd swings of K_s T / H ~ 1e-2 rad/s at rest)
CONFIRM_MIN_TIME = 0.5  # s: the shortest confirmation run (its fitted half spans 125 periods of
# a 500 Hz chattering)
MAX_CONFIRM = 4  # growing modes tried per instant, fastest first
DIVERGED_GROWTH = AMPLIFICATION  # from a start-up's 1e-4 rad to a divergence's 1 rad
CONFIRM_TIME = 2.0  # s: the longest confirmation run (a mode's nonlinear rate is fitted
# over its second half: 1 s for the slow modes)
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
    # a growing mode (rate > GROWTH_TOL) that the nonlinear loop, started on it, also grows
    # (`_confirm`); False for a mode the loop's nonlinearity bounds (a boundary layer's
    # chattering, a limit cycle) and for a decaying one
    confirmed: bool = False
    at_rest: bool = False  # the reference holds still from this instant to the run's end
    # the confirmed mode's rate in the loop: the slower of the linear and the nonlinear
    # loop's (`_confirm`); nan where no growing mode was confirmed
    loop_rate: float = math.nan

    @property
    def rate(self) -> float:
        """The growth rate the verdict uses: the loop's if a mode was confirmed, else <= 0."""
        return self.loop_rate if self.confirmed else min(self.growing.rate, 0.0)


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
        return max(self.points, key=lambda p: (p.rate, p.growing.rate))

    @property
    def growth(self) -> float:
        """ln of the amplification of an error over the moving part of the path: the
        integral of the positive confirmed growth rates, linear between the instants
        (trapezoids), up to the instant the reference comes to rest."""
        total = 0.0
        for a, b in zip(self.points, self.points[1:]):
            if a.at_rest:
                break
            total += 0.5 * (max(a.rate, 0.0) + max(b.rate, 0.0)) * (b.t - a.t)
        return total

    @property
    def verdict(self) -> str:
        """'' if not found unstable, else why: a point whose settling diverged, a confirmed
        growing mode where the reference rests (it grows for as long as the run holds
        still), or an amplification above AMPLIFICATION along the moving path."""
        for p in self.points:
            if p.at_rest and p.rate > GROWTH_TOL:
                return f"at rest from t = {p.t:.3f} s" + (
                    "" if p.settled else ", diverged while settling")
        if self.growth > math.log(AMPLIFICATION):
            return (f"an error grows {_times(self.growth)} along the path "
                    f"(more than {AMPLIFICATION:g}x)")
        return ""

    @property
    def stable(self) -> bool:
        """Not found unstable (True too for a loop that was `not_checked`)."""
        return not self.verdict

    def refusal(self) -> str:
        w = self.worst
        m = w.growing
        joints = ", ".join(str(j + 1) for j in m.joints) or "none"
        return (f"stability check: the loop of '{self.scenario}' is unstable ({self.verdict}): "
                f"a mode growing at {m.rate:+.3g} 1/s ({m.frequency:.3g} Hz) in joints {joints} "
                f"at t = {w.t:.3f} s ({m.where}; spectral radius {w.spectral_radius:.6f} per "
                f"{self.control_period:g} s period); `sensorless check` shows the modes, "
                f"--no-check (check=False) runs anyway")

    def table(self) -> str:
        if not self.checked:
            return f"not checked: {self.not_checked}"
        head = (f"{'t s':>7}  {'radius':>9}  {'growing/slowest mode':<44}  "
                f"{'fastest mode':<44}  {'neutral':>7}")
        lines = [head]
        for p in self.points:
            note = ""
            if not p.settled:
                note = "  (diverged while settling)"
            elif p.growing.rate > GROWTH_TOL:
                note = (f"  (grows in the loop at {p.loop_rate:+.3g} 1/s)" if p.confirmed
                        else "  (bounded in the loop)")
            if p.at_rest:
                note += "  (at rest)"
            lines.append(f"{p.t:7.3f}  {p.spectral_radius:9.6f}  {p.growing.describe():<44}  "
                         f"{p.fastest.describe():<44}  {p.neutral:7d}" + note)
        verdict = ("stable" if self.stable else f"UNSTABLE ({self.verdict})") + (
            f": largest confirmed growth rate {self.worst.rate:+.3g} 1/s "
            f"(unstable above {GROWTH_TOL:g} 1/s at rest), error amplification along the path "
            f"{_times(self.growth)} (unstable above {AMPLIFICATION:g}x); "
            f"{len(self.points)} points, {self.points[0].size} states, {self.seconds:.2f} s")
        return "\n".join(lines + [verdict])

    def as_dict(self) -> dict:
        return {"scenario": self.scenario, "control_period": self.control_period,
                "stable": self.stable, "checked": self.checked, "verdict": self.verdict,
                "not_checked": self.not_checked, "growth_tolerance": GROWTH_TOL,
                "amplification": math.exp(min(self.growth, 700.0)) if self.points else 1.0,
                "amplification_tolerance": AMPLIFICATION, "seconds": self.seconds,
                "points": [dataclasses.asdict(p) for p in self.points]}


def _times(growth) -> str:
    """An amplification exp(growth) as text ('e^G x' beyond what a float prints well)."""
    return f"{math.exp(growth):.3g}x" if growth < 50.0 else f"e^{growth:.3g}x"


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
        self.n_done = int(n_done)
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


def _marched(refs, k, n_hold):
    """The run's own reference up to sample k, then held at sample k for n_hold samples
    (zero velocity and acceleration), with the run's arrays' types: the loop reaches the
    pose as the run does (its start-up, its adaptation and force integral on the way) and
    then rests there."""
    held = _frozen_references(refs, k, n_hold)

    def joined(a, b):
        out = np.ascontiguousarray(np.concatenate([a[:k], b]))
        out.flags.writeable = a.flags.writeable
        return out

    dt = refs.t[1] - refs.t[0] if len(refs.t) > 1 else 1.0
    return dataclasses.replace(refs, t=refs.t[0] + np.arange(k + n_hold) * dt,
                               q_des=joined(refs.q_des, held.q_des),
                               qd_des=joined(refs.qd_des, held.qd_des),
                               qdd_des=joined(refs.qdd_des, held.qdd_des),
                               x_des=joined(refs.x_des, held.x_des),
                               lam_des=joined(refs.lam_des, held.lam_des))


def _held_args(prep, k, n_steps):
    """The loop's arguments along the run's reference to sample k and then held there for
    n_steps periods (`_marched`), with ideal sensing, the parameter change only if the run
    has made it by sample k, and no stop at the run's speed and force bounds (they are
    limits a run is stopped at, not dynamics)."""
    from .simulate import loop_arguments

    refs = _marched(prep.references, k, n_steps)
    args = loop_arguments(dataclasses.replace(prep, references=refs), keep=False)
    return args._replace(sensing=_ideal_sensing(args.sensing),
                         plant=args.plant._replace(change_step=args.plant.change_step
                                                   if k >= prep.change_step
                                                   else args.plant.change_step + 10 ** 9,
                                                   max_joint_speed=math.inf, max_force=math.inf))


def _held_steps(args, prep, k, n_steps):
    """`args` with the (unramped) reference held at sample k for n_steps periods."""
    held = _frozen_references(prep.references, k, n_steps)
    return args._replace(references=type(args.references)(
        held.q_des, held.qd_des, held.qdd_des, held.lam_des, held.x_des))


def linearise(prep, k, settle_time=SETTLE_TIME):
    """(A, period map, settled, x_eq, one-period arguments) of the loop of `prep` at sample
    k of its reference path: A = dx_{k+1}/dx_k at the state x_eq the loop settles to."""
    sc = prep.scenario
    T = sc.control_period
    settle = max(1, int(round(settle_time / T)))
    args = _held_args(prep, k, settle)
    period = _PeriodMap(args)
    if period.size > MAX_STATES:
        raise _TooLarge(period.size)
    x0 = period.get()
    _, status = period(x0)  # settle at rest on the pose
    x_eq = period.get()
    settled = status == 0 and bool(np.all(np.isfinite(x_eq)))
    period.settle_time = max(period.n_done - k, 1) * T  # how long it stayed finite at rest
    if not settled:
        x_eq = x0
    one = _held_steps(args, prep, k, 1)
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
    return A, period, settled, x_eq, one


def _confirm(period, x_eq, vector, rate, frequency, prep, k, at_rest=False) -> float:
    """The growth rate (1/s) at which the nonlinear loop grows the mode the linearisation
    found: the loop run at rest from x_eq perturbed along the mode's real part
    (CONFIRM_SIZE in the state's relative scale 1 + abs(x)), against the loop run from x_eq
    itself (x_eq need not be exactly at rest: a boundary layer's chattering), for 1.5 times
    the time the linear mode needs to grow by CONFIRM_GROWTH (at least CONFIRM_MIN_TIME, at
    most CONFIRM_TIME; CONFIRM_TIME at rest). The
    rate is the least-squares slope of ln of the deviation's envelope (its running maximum
    over one period of the mode) over the run's second half, after the other modes' decay:
    about 0 for a mode the loop's nonlinearity bounds (a limit cycle), the nonlinear
    loop's own rate for one it grows (slower than the linear rate where a saturation
    opens part of the loop), inf if the perturbed loop stops (non-finite)."""
    T = prep.scenario.control_period
    # at rest the full CONFIRM_TIME: a mode there grows for as long as the run holds still,
    # and a saturation can slow it to a few 1/s that show only after the first 0.5 s
    horizon = CONFIRM_TIME if at_rest else min(
        CONFIRM_TIME, max(CONFIRM_MIN_TIME, 1.5 * math.log(CONFIRM_GROWTH) / rate))
    n_total = max(4, int(round(horizon / T)))
    chunk = max(1, n_total // 200)  # compare every `chunk` periods (one call each)
    n_chunks = max(4, n_total // chunk)
    step_args = _held_steps(period.args, prep, k, chunk)
    scale = 1.0 + np.abs(x_eq)
    v = np.real(vector)
    size = np.max(np.abs(v) / scale)
    if not size > 0 or not np.isfinite(size):
        return math.inf
    xp = x_eq + CONFIRM_SIZE * v / size
    xr = x_eq.copy()
    deviation = np.empty(n_chunks)
    for c in range(n_chunks):
        xr, _ = period(xr, step_args)
        xp, status = period(xp, step_args)
        with np.errstate(invalid="ignore", over="ignore"):
            deviation[c] = np.max(np.abs(xp - xr) / scale)
        if status != 0 or not np.isfinite(deviation[c]):
            return math.inf  # the perturbed loop stopped (non-finite): it grows
    span = max(1, int(round(1.0 / max(frequency, 1.0 / horizon) / (chunk * T))))
    envelope = np.array([deviation[max(0, c - span + 1):c + 1].max() for c in range(n_chunks)])
    half = np.arange(n_chunks // 2, n_chunks)
    t = (half + 1) * chunk * T
    slope = float(np.polyfit(t, np.log(np.maximum(envelope[half], 1e-300)), 1)[0])
    # a mode whose horizon its linear rate set must grow at least e-fold over the fitted
    # half (a saturated limit cycle's envelope wanders by tens of % over it)
    if horizon < CONFIRM_TIME and slope * 0.5 * horizon < 1.0:
        return 0.0
    return slope


class _TooLarge(Exception):
    """The loop's state is larger than MAX_STATES (its size is the argument)."""


def _analyse(A, period, n, T, t, settled, n_params):
    """(PointResult, [(Mode, eigenvector over the whole state)] of the growing modes)."""
    labels = period.labels
    # the controller's p_hat: its first n_params entries (every controller keeps it there)
    start = int(np.flatnonzero(labels == "controller")[0]) if np.any(labels == "controller") else 0
    rows = np.arange(start, start + n_params) if np.any(labels == "controller") else np.arange(0)
    if not np.all(np.isfinite(A)):
        bad = Mode(math.inf, 0.0, math.inf, (), "non-finite linearisation")
        return PointResult(t, math.inf, bad, bad, 0, period.size, False), []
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
    # the growing modes, fastest first, one of each complex pair, for `_confirm`
    candidates = []
    for j in live[np.argsort(-rates[live])]:
        if rates[j] <= GROWTH_TOL or len(candidates) >= MAX_CONFIRM:
            break
        if mus[j].imag < 0:
            continue
        vector = back(vectors[:, [j]])[:, 0]
        candidates.append((_mode(mus[j], vector, labels, n, T), vector))
    return PointResult(
        t=float(t), spectral_radius=float(np.max(np.abs(mus[live]))),
        growing=_mode(mus[grow], back(vectors[:, [grow]])[:, 0], labels, n, T),
        fastest=_mode(mus[fast], back(vectors[:, [fast]])[:, 0], labels, n, T),
        neutral=int(conserved + np.sum(neutral)), size=period.size,
        settled=settled), candidates


def rest_start(references) -> int:
    """The first sample from which the reference holds still to the end (the pose, the
    force and the tool's target no longer change; the last sample if it never rests)."""
    def changes(a):  # 1e-9 relative: the references' round-off (their derivatives by
        # differences hold ~4e-12 rad/s where the pose is still) is no motion
        a = a.reshape(len(a), -1)
        return np.flatnonzero(np.any(np.abs(a - a[-1]) > 1e-9 * (1.0 + np.abs(a[-1])), axis=1))

    last = -1
    for a in (references.q_des, references.qd_des, references.lam_des, references.x_des):
        c = changes(np.asarray(a))
        if len(c):
            last = max(last, int(c[-1]))
    return last + 1


def _point(prep, k, rest) -> PointResult:
    """The check at sample k: linearised (`linearise`), analysed, its growing mode
    confirmed in the nonlinear loop (`_confirm`), at rest if k >= rest."""
    T = prep.scenario.control_period
    A, period, settled, x_eq, _ = linearise(prep, int(k))
    result, candidates = _analyse(A, period, prep.robot.n, T, prep.t[k], settled,
                                  len(prep.robot.p_nominal))
    confirmed, loop_rate = False, math.nan
    if settled:
        # the fastest growing mode the nonlinear loop grows too, at the slower of its
        # linear and its nonlinear rate; one the loop bounds (a boundary layer's steep
        # slope saturated within the chattering) is passed over
        for mode, vector in candidates:
            measured = _confirm(period, x_eq, vector, mode.rate, mode.frequency, prep, int(k),
                                at_rest=bool(k >= rest and rest < len(prep.t) - 1))
            if measured > GROWTH_TOL:
                result, confirmed = dataclasses.replace(result, growing=mode), True
                loop_rate = min(mode.rate, measured)
                break
    else:
        # the loop diverged on its way to this pose or while held there: its rate is the
        # linearisation's at the state it started from if that grows, else that of an error
        # of the start-up's size (1e-4 rad) growing to a divergence's (1 rad) in the time
        # it stayed finite at the pose
        linear = result.growing.rate
        rate = linear if math.isfinite(linear) and linear > GROWTH_TOL else \
            math.log(DIVERGED_GROWTH) / max(period.settle_time, T)
        result = dataclasses.replace(result, growing=dataclasses.replace(
            result.growing, rate=rate, where=result.growing.where + "; diverged while settling"))
        confirmed, loop_rate = True, rate
    at_rest = bool(k >= rest and rest < len(prep.t) - 1)
    return dataclasses.replace(result, confirmed=confirmed, at_rest=at_rest, loop_rate=loop_rate)


def check_prepared(prep, points=POINTS) -> Report:
    """The check of a prepared scenario (`simulate.prepare`) at `points` instants spread
    over its reference path up to where it comes to rest (the first at t = 0, the last the
    resting pose), refined (up to MAX_POINTS, down to MIN_SPACING) around the instants
    whose confirmed growing modes make the path's error amplification (`Report.growth`)."""
    start = time.perf_counter()
    T = prep.scenario.control_period
    rest = rest_start(prep.references)
    last = min(rest, len(prep.t) - 1)
    ks = np.unique(np.linspace(0, last, max(1, points)).round().astype(int))
    found = {}
    try:
        for k in ks:
            found[int(k)] = _point(prep, int(k), rest)
        while len(found) < MAX_POINTS:
            report = Report(prep.scenario.name, T, tuple(found[k] for k in sorted(found)), 0.0)
            if report.growth <= 0.5 * math.log(AMPLIFICATION) or \
                    report.verdict.startswith("at rest"):
                break  # the verdict no finer sampling can change
            order = sorted(found)
            wide = [(a, b) for a, b in zip(order, order[1:])
                    if (found[a].rate > 0 or found[b].rate > 0) and not found[a].at_rest
                    and (b - a) * T > MIN_SPACING and (a + b) // 2 not in found]
            if not wide:
                break
            for a, b in wide[:MAX_POINTS - len(found)]:
                found[(a + b) // 2] = _point(prep, (a + b) // 2, rest)
    except _TooLarge as exc:
        why = (f"the loop's state holds {exc.args[0]} numbers, more than the {MAX_STATES} "
               "the check linearises (online identification on an arm in 3-D, or a task "
               "of phases, whose controller keeps its per-step trace); the run is not "
               "checked")
        return Report(prep.scenario.name, T, (), time.perf_counter() - start, why)
    return Report(prep.scenario.name, T, tuple(found[k] for k in sorted(found)),
                  time.perf_counter() - start)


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
