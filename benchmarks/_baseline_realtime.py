"""Baseline for benchmarks (e): the per-step API as of git d33dc3e, before the sample,
torque and budget checks (frozen copy, not part of the package).

Per-step API: a scenario's observer + controller for a real control loop.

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

A call allocates no arrays: the state lives in one preallocated buffer, the torque and the
estimates are read-only views into it, and the compiled step is called with five arguments
so that numba's dispatch stays short.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sensorless import controllers, observers
from sensorless.borrow import borrowed
from sensorless.errors import ConfigError
from sensorless.loop import control_step, observer_model
from sensorless.simulate import loop_arguments, prepare

# Status codes of `_realtime_step`, turned into ConfigError messages by `step`.
_OK = 0
_NON_FINITE = 1
_OFF_GRID = 2
_BACKWARDS = 3
_SKIPPED = 4
_PAST_END = 5

# Header of the integer index array; the segment bounds of `buffer` follow it.
_OBS_KIND, _OBS_MODEL, _CTRL_KIND, _CHANGE_STEP, _LAST_K, _N_P = range(6)
_SEGMENTS = ("obs_params", "obs_state", "p_model_schedule", "ctrl_params", "ctrl_state",
             "surface", "period", "y", "qd_hat", "z_hat", "tau", "obs_work", "ctrl_work",
             "p_adaptive", "p_hat", "lam_hat")
_SEG = {name: i for i, name in enumerate(_SEGMENTS)}
_HEADER = 6


@njit(cache=True)
def _segment(buffer, index, i):
    return buffer[index[_HEADER + 2 * i]:index[_HEADER + 2 * i + 1]]


@njit(cache=True)
def _realtime_step(t, q_measured, buffer, index, references):
    """One control instant t_k = k T of the per-step API; returns a status code.

    Checks t (the next control instant) and q_measured (finite) before anything changes.
    references (n_steps, 3 n + 1) = [q_des | qd_des | qdd_des | lam_des] per instant.
    """
    q_measured, buffer, index, references = borrowed((q_measured, buffer, index, references))
    n = q_measured.shape[0]
    T = _segment(buffer, index, 6)[0]
    k = index[_LAST_K] + 1
    if not abs(t - k * T) <= 1e-6 * T:
        if t < k * T:
            return _BACKWARDS
        if abs(t / T - math.floor(t / T + 0.5)) <= 1e-6:
            return _SKIPPED
        return _OFF_GRID
    if k >= references.shape[0]:
        return _PAST_END
    for j in range(n):
        if not math.isfinite(q_measured[j]):
            return _NON_FINITE
    obs_state = _segment(buffer, index, 1)
    ctrl_state = _segment(buffer, index, 4)
    n_p = index[_N_P]
    schedule = _segment(buffer, index, 2).reshape((2, n_p))
    y = _segment(buffer, index, 7)
    qd_hat = _segment(buffer, index, 8)
    z_hat = _segment(buffer, index, 9)
    tau = _segment(buffer, index, 10)
    p_hat = _segment(buffer, index, 14)
    for j in range(n):
        y[j] = q_measured[j]  # ideal sensing in `simulate` copies q(t_k) the same way
    after = 1 if k >= index[_CHANGE_STEP] else 0
    p_model = observer_model(index[_OBS_MODEL], schedule, after, ctrl_state,
                             _segment(buffer, index, 13))
    for c in range(n_p):  # the p_hat tau_k is computed with, as simulate logs it
        p_hat[c] = ctrl_state[c] if c < ctrl_state.shape[0] else 0.0
    row = references[k]
    lam_hat = control_step((index[_OBS_KIND], _segment(buffer, index, 0), obs_state),
                           (index[_CTRL_KIND], _segment(buffer, index, 3), ctrl_state),
                           p_model, y, (row[0:n], row[n:2 * n], row[2 * n:3 * n], row[3 * n]),
                           _segment(buffer, index, 5), T,
                           (_segment(buffer, index, 11), _segment(buffer, index, 12)),
                           (qd_hat, z_hat, tau), 0.0)
    _segment(buffer, index, 15)[0] = lam_hat
    index[_LAST_K] = k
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
        if scenario.observer.kind not in observers.REGISTRY:
            raise ConfigError("observer.kind", scenario.observer.kind,
                              "the per-step API needs an observer that works from joint "
                              f"angles: one of {', '.join(observers.REGISTRY)}")
        prep = prepare(scenario)
        plant, _, observer, controller, references, _, _ = loop_arguments(prep, keep=False)
        obs_kind, obs_params, obs_state, obs_model, schedule = observer
        ctrl_kind, ctrl_params, ctrl_state = controller
        q_des, qd_des, qdd_des, lam_des, _ = references
        n, n_p = q_des.shape[1], schedule.shape[1]
        self.scenario = scenario
        self.control_period = float(plant[7])
        self.n_steps = len(q_des)
        contents = {
            "obs_params": obs_params, "obs_state": obs_state,
            "p_model_schedule": schedule.ravel(), "ctrl_params": ctrl_params,
            "ctrl_state": ctrl_state, "surface": plant[4], "period": [self.control_period],
            "y": np.zeros(n), "qd_hat": np.zeros(n), "z_hat": np.zeros(n), "tau": np.zeros(n),
            "obs_work": np.zeros(observers.WORK_SIZE),
            "ctrl_work": np.zeros(controllers.WORK_SIZE), "p_adaptive": np.zeros(n_p),
            "p_hat": np.zeros(n_p), "lam_hat": [0.0],
        }
        sizes = [len(contents[name]) for name in _SEGMENTS]
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        self._buffer = np.concatenate([np.asarray(contents[name], float) for name in _SEGMENTS])
        self._index = np.zeros(_HEADER + 2 * len(_SEGMENTS), dtype=np.int64)
        self._index[[_OBS_KIND, _OBS_MODEL, _CTRL_KIND, _CHANGE_STEP, _LAST_K, _N_P]] = (
            obs_kind, obs_model, ctrl_kind, plant[3], -1, n_p)
        self._index[_HEADER::2] = bounds[:-1]
        self._index[_HEADER + 1::2] = bounds[1:]
        self._references = np.ascontiguousarray(np.column_stack([q_des, qd_des, qdd_des, lam_des]))
        self._n = n
        view = {name: self._buffer[bounds[i]:bounds[i + 1]] for i, name in enumerate(_SEGMENTS)}
        self._tau = _read_only(view["tau"])
        self._qd_hat = _read_only(view["qd_hat"])
        self._p_hat = _read_only(view["p_hat"])
        self._lam_hat = view["lam_hat"]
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
        status = _realtime_step(t, q, self._buffer, self._index, self._references)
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
        k = int(self._index[_LAST_K])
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
        k = int(self._index[_LAST_K]) + 1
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
