"""Per-step API: a scenario's observer + controller for a real control loop.

    ctrl = RealtimeController(scenarios.load("paper-fig2-3"))
    for k in range(ctrl.n_steps):                # every T seconds, in your real-time loop
        tau = ctrl.step(k * ctrl.control_period, read_encoders())
        send_torque(tau)                         # copy it if you keep it: see `step`

Each call runs steps 2-4 of the closed loop (`loop.control_step`: observe, control, advance
the observer) on the angles you measured, with the same compiled kernel `simulate` uses,
so that fed with the plant's samples it reproduces `simulate` bit for bit. The scenario's
sensing and actuation models are not applied: `q_measured` is what your encoders give and
the returned torque is the commanded one. The plant parameters the scenario declares are
used only where the scenario says the observer follows them (observer model "true").

A call allocates no arrays: the state lives in the kinds' bundles and one named group
(`Realtime`), built once; the torque and the estimates are read-only views into it.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit
from numba.typed import List

from . import observers
from .borrow import borrowed
from .errors import ConfigError
from .loop import Estimates, control_step, observer_model
from .simulate import loop_arguments, prepare

# Status codes of `_realtime_step`, turned into ConfigError messages by `step`.
_OK = 0
_NON_FINITE = 1
_OFF_GRID = 2
_BACKWARDS = 3
_SKIPPED = 4
_PAST_END = 5

# Everything one step reads and writes, by name. `counters` = [last k, change step];
# `references` (n_steps, 3 n + 1) = [q_des | qd_des | qdd_des | lam_des] per instant.
Realtime = namedtuple("Realtime", "robot surface observer observer_model controller "
                                  "references counters control_period y out p_hat lam_hat")


@njit(cache=True)
def _boxed(rt):
    """`rt` in a one-element typed list: numba unboxes the list (one object) on each call
    instead of the two dozen arrays of `rt`."""
    box = List()
    box.append(rt)
    return box


@njit(cache=True)
def _realtime_step(t, q_measured, box):
    """One control instant t_k = k T of the per-step API; returns a status code.

    Checks t (the next control instant) and q_measured (finite) before anything changes.
    box = _boxed(Realtime(...)).
    """
    rt = box[0]
    q_measured, rt = borrowed((q_measured, rt))
    n = q_measured.shape[0]
    T = rt.control_period
    counters = rt.counters
    k = counters[0] + 1
    if not abs(t - k * T) <= 1e-6 * T:
        if t < k * T:
            return _BACKWARDS
        if abs(t / T - math.floor(t / T + 0.5)) <= 1e-6:
            return _SKIPPED
        return _OFF_GRID
    references = rt.references
    if k >= references.shape[0]:
        return _PAST_END
    for j in range(n):
        if not math.isfinite(q_measured[j]):
            return _NON_FINITE
    y = rt.y
    ctrl_state = rt.controller.state
    p_hat = rt.p_hat
    for j in range(n):
        y[j] = q_measured[j]  # ideal sensing in `simulate` copies q(t_k) the same way
    after = 1 if k >= counters[1] else 0
    p_model = observer_model(rt.observer_model, after, ctrl_state)
    for c in range(p_hat.shape[0]):  # the p_hat tau_k is computed with, as simulate logs it
        p_hat[c] = ctrl_state[c] if c < ctrl_state.shape[0] else 0.0
    row = references[k]
    rt.lam_hat[0] = control_step(rt.robot, rt.surface, rt.observer, rt.controller, p_model, y,
                                 row[0:n], row[n:2 * n], row[2 * n:3 * n], row[3 * n], T,
                                 rt.out)
    counters[0] = k
    return _OK


def _read_only(array):
    view = array.view()
    view.flags.writeable = False
    return view


class RealtimeController:
    """The observer and controller of `scenario`, one control instant per `step` call.

    Built from the scenario's observer, controller, surface, trajectory and force profile
    (validated as `simulate` validates them). Calls must come at consecutive control
    instants t_k = k T, k = 0, 1, ..., n_steps - 1 (the observer advances one period per
    call). Not thread-safe: one object per control loop.
    """

    def __init__(self, scenario):
        kind = observers.REGISTRY.get(scenario.observer.kind)
        if kind is None or kind.READS_TRUTH:
            raise ConfigError("observer.kind", scenario.observer.kind,
                              "the per-step API needs an observer that works from joint "
                              "angles: one of "
                              + ", ".join(k for k, v in observers.REGISTRY.items()
                                          if not v.READS_TRUTH))
        prep = prepare(scenario)
        args = loop_arguments(prep, keep=False)
        refs = args.references
        n, n_p = refs.q_des.shape[1], args.plant.p_schedule.shape[1]
        self.scenario = scenario
        self.control_period = float(args.plant.control_period)
        self.n_steps = len(refs.q_des)
        out = Estimates(np.zeros(n), np.zeros(n), np.zeros(n))
        self._rt = Realtime(
            robot=args.robot, surface=args.surface, observer=args.observer,
            observer_model=args.observer_model, controller=args.controller,
            references=np.ascontiguousarray(np.column_stack([refs.q_des, refs.qd_des,
                                                             refs.qdd_des, refs.lam_des])),
            counters=np.array([-1, args.plant.change_step], dtype=np.int64),
            control_period=self.control_period, y=np.zeros(n), out=out, p_hat=np.zeros(n_p),
            lam_hat=np.zeros(1))
        self._box = _boxed(self._rt)
        self._n = n
        self._tau = _read_only(out.tau)
        self._qd_hat = _read_only(out.qd_hat)
        self._p_hat = _read_only(self._rt.p_hat)
        self._lam_hat = self._rt.lam_hat
        self._sample = np.zeros(n)

    def step(self, t, q_measured):
        """The commanded torque tau_k (N m) at t = t_k from the measured angles q (rad).

        Returns a read-only view of the controller's torque buffer: the same array on
        every call, overwritten by the next one (copy it to keep it). Raises ConfigError
        for a q that is not `n` finite numbers, or a t that is not the next control instant.
        """
        q = q_measured
        if not (type(q) is np.ndarray and q.dtype == np.float64 and q.shape == self._tau.shape
                and q.flags.c_contiguous):
            q = self._as_sample(q_measured)
        if type(t) is not float:
            t = self._as_time(t)
        status = _realtime_step(t, q, self._box)
        if status != _OK:
            self._reject(status, t, q)
        return self._tau

    @property
    def qd_hat(self) -> np.ndarray:
        """The observer's joint velocity estimate at the last step, rad/s (read-only view)."""
        return self._qd_hat

    @property
    def lam_hat(self) -> float:
        """The estimated contact force at the last step, N."""
        return float(self._lam_hat[0])

    @property
    def p_hat(self) -> np.ndarray:
        """The parameter estimate the last torque was computed with (read-only view)."""
        return self._p_hat

    @property
    def t(self) -> float | None:
        """The time of the last step, s (None before the first)."""
        k = int(self._rt.counters[0])
        return None if k < 0 else k * self.control_period

    def _as_sample(self, q_measured):
        try:
            q = np.asarray(q_measured, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError("q_measured", q_measured,
                              f"allowed: {self._n} joint angles in rad") from None
        if q.shape != (self._n,):
            raise ConfigError("q_measured", np.asarray(q_measured).tolist(),
                              f"allowed: {self._n} joint angles in rad (shape ({self._n},), "
                              f"got shape {q.shape})")
        np.copyto(self._sample, q)
        return self._sample

    def _as_time(self, t):
        try:
            return float(t)
        except (TypeError, ValueError):
            raise ConfigError("t", t, "allowed: the next control instant in s") from None

    def _reject(self, status, t, q):
        k = int(self._rt.counters[0]) + 1
        expected = f"the next control instant is t = {k * self.control_period:.6g} s"
        if status == _NON_FINITE:
            raise ConfigError("q_measured", q.tolist(), "allowed: finite joint angles in rad")
        if status == _PAST_END:
            raise ConfigError("t", t, f"past the scenario's last control instant "
                                      f"t = {(self.n_steps - 1) * self.control_period:.6g} s")
        why = {_BACKWARDS: "time went backwards or repeated",
               _SKIPPED: "control instants were skipped",
               _OFF_GRID: f"not on the control grid t = k * {self.control_period:g} s"}[status]
        raise ConfigError("t", t, f"{why}; {expected} (one call per control period)")


__all__ = ["RealtimeController"]
