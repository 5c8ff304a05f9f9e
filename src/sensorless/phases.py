"""A task made of phases: approach, touch, press, slide, leave (the `phased-hybrid` controller).

The phase machine runs inside the compiled controller kernel, one call per control instant,
and switches on events computed from what the controller measures: the sampled angles y and
the observer's estimates. It never reads the plant's truth. The phases, in order:

    approach  free motion along the model surface's normal, from `start_height` above it,
              at `approach_speed` (smoothly reached over `ramp_time`); the paper's law
              with the force loop off (full joint-space position control, same adaptation).
    touch     begins at the first contact sample (`touch_signal`: lam_hat above its
              free-motion baseline by `touch_threshold`, or the measured normal
              acceleration above `accel_threshold`; `glr_signal`: the height test, a
              generalized likelihood ratio for the quadratic deviation a contact gives
              the measured tool height, against the free-motion noise measured on line),
              still in position control. Confirmed
              after `touch_samples` contact samples in a row (the model surface is then
              corrected through the measured touch point), rejected at the first sample
              without (back to approach). A confirmed touch lasts `settle_time` from its
              start, so that lam_hat (the observer's lag, about 3 / omega0) has caught up
              with the contact force before the force loop takes over from it. With
              `touch_push` (default) the approach reference keeps moving during touch:
              the position loop presses on with a force that grows with its error, which
              holds the tool on the surface through the impact. Measured on
              a465-approach-line: the hybrid law switched on at confirmation, with lam_hat
              still near 0, let the impact bounce the tool off for 141 samples; holding
              the reference at the touch point instead, 46 samples; pushing on, none.
    press     the paper's hybrid law (eqs. 28-32) on the corrected model surface; lam_des
              ramps from lam_hat at press's start to the slide's first desired force over
              `press_time` (a quintic ramp), the tool held tangentially.
    slide     the scenario's trajectory along the (corrected) model surface, started at the
              touch point, with the scenario's force profile on the slide's own clock.
    leave     lam_des ramps to 0 over `leave_time` (hybrid law), then the force loop is
              switched off and the tool retreats along the normal by `retreat_height` at
              `retreat_speed`, from the height it measured at the switch (bumpless). From
              leave's start the reference arc length integrates the measured tool point's
              drift along the model line (`hold_gain`), so that the tool leaves from
              where it was: the position loop alone would leave the joints' Coulomb
              friction over its stiffness as a shift along the surface.
    done      position control holding the retreated pose.

Surface correction (`correct_surface`): at confirmation the model surface is moved along
its normal through the measured touch point (FK(y)); while sliding, the measured tool points
are fitted by least squares with a line (running sums, O(1) memory), and once they span
`fit_span` along the tangent the model's normal and offset are set to the fit's. The fit
uses positions, not the direction of lam_hat: with surface friction the estimated contact
force leans by atan(mu) (5.7 deg at mu = 0.1) from the normal, more than the tilt it would
have to find (see docs/tasks.md).

State layout of the `phase` array (named offsets below) and the per-step `trace` (q_des,
lam_des, the reference height above the model surface, the reference arc length, the phase
code) are written down once here; the Python side reads them after the run (`annotate`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .linalg import solve3
from .robots import interface as rb

# phase codes, in order (the `phase` column of a Result)
APPROACH, TOUCH, PRESS, SLIDE, LEAVE, DONE = range(6)
NAMES = ("approach", "touch", "press", "slide", "leave", "done")

# offsets of the `phase` state array
P_CODE = 0  # the current phase
P_K = 1  # control instants done
P_START = 2  # the instant the current phase began
P_ABOVE = 3  # consecutive samples with lam_hat above the threshold
P_LAM0 = 4  # lam_des at the start of press / leave
P_D = 5  # the reference height above the model surface, m (approach and retreat)
P_STAGE = 6  # leave: 0 force ramp down, 1 retreat
P_D0 = 7  # the height the retreat starts from, m
P_T0 = 8  # the instant the current leave stage began
P_FIT = 9  # 6 floats: count, sum u, sum v, sum uu, sum uv, max |u| (the line fit)
P_FRAME = 15  # 4 floats: the touch point (x, y) and the model normal at the slide's start
P_S = 19  # the reference arc length of the current instant, m
P_BASE = 26  # the baseline of lam_hat in free motion (its low-pass), N
P_H1 = 27  # the measured height above the model surface one and two instants ago, m
P_H2 = 28
P_SIGNAL = 29  # the last detection signals: lam_hat - baseline (N), normal acceleration
P_ACCEL = 30
P_SWITCH = 20  # 6 floats: the instant each phase (by code) last began, -1: never
P_DA = 31  # the height the current approach segment started from, m
P_TA = 32  # the instant it started
P_CONFIRMED = 33  # touch: 1 once confirmed
P_GLR_COUNT = 34  # the height test: free-motion samples its noise levels have seen
P_GLR_STAT = 35  # its last statistic (the largest normalised template output)
P_HOLD_S = 36  # leave: the measured tool point's arc length at leave's start, m (held)
P_HOLD_C = 37  # leave: the correction of the reference arc length that holds it there, m
P_S_LEAVE = 38  # leave: the reference arc length at leave's start, m
# the height test (`glr_signal`): a window of GLR_HISTORY samples, onsets in its last
# GLR_ONSETS samples, a trend of order GLR_ORDER (a + b t) projected out
GLR_HISTORY = 52
GLR_ONSETS = 12
GLR_ORDER = 1
P_GLR_RING = 40  # GLR_HISTORY floats: the last residuals (measured - reference height), m
P_GLR_VAR = P_GLR_RING + GLR_HISTORY  # GLR_ONSETS floats: each template's free-motion variance
P_QW = P_GLR_VAR + GLR_ONSETS  # n floats: the last q_des (the IK's warm start)


def phase_size(n: int) -> int:
    return P_QW + n


# offsets of the `settings` array
S_START_HEIGHT = 0
S_SPEED = 1
S_DEPTH = 2
S_THRESHOLD = 3
S_SAMPLES = 4
S_PRESS_TIME = 5
S_LEAVE_TIME = 6
S_RETREAT_HEIGHT = 7
S_RETREAT_SPEED = 8
S_RAMP_TIME = 9
S_CORRECT = 10
S_S0 = 11  # the arc length of the approach line's foot on the nominal surface
S_PHI_TOOL = 12
S_ORIGIN = 13  # 2: the nominal surface's point at s = 0
S_TANGENT = 15  # 2: its unit tangent
S_FIT_SPAN = 17
S_BASELINE_TIME = 18
S_ACCEL_THRESHOLD = 19
S_DETECT_AFTER = 20
S_SETTLE_TIME = 21
S_BLEND_TIME = 22
S_TOUCH_PUSH = 23
S_SUBTRACT = 24
S_GLR_THRESHOLD = 25  # the height test's threshold on its normalised statistic; 0: off
S_GLR_FLOOR = 26  # the floor of its templates' noise deviation, m
S_HOLD_GAIN = 27  # leave: the gain of the tangential hold on the measured position, 1/s
S_GLR_U = 28  # GLR_ONSETS x GLR_HISTORY: the templates, trend projected out, unit gain
N_SETTINGS = S_GLR_U + GLR_ONSETS * GLR_HISTORY

# columns of the per-step trace
T_LAM_DES = 0  # then T_HEIGHT, T_S, T_CODE, the two detection signals, the measured
# height, the height test's statistic, then q_des (n)
T_HEIGHT = 1
T_S = 2
T_CODE = 3
T_SIGNAL = 4  # lam_hat - its baseline, N (approach and touch; 0 elsewhere)
T_ACCEL = 5  # the measured normal acceleration, m/s^2 (approach and touch; 0 elsewhere)
T_MEASURED = 6  # the measured tool point's height above the model surface, m (every phase)
T_GLR = 7  # the height test's statistic (approach and touch; 0 elsewhere)
T_Q = 8


def trace_width(n: int) -> int:
    return T_Q + n


@njit(cache=True, error_model="numpy", inline="always")
def smoothstep(u):
    """(S, dS/du, d2S/du2) of the quintic S(u) = 10u^3 - 15u^4 + 6u^5, clamped to [0, 1]."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (u * u * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u * u * (1.0 - u) * (1.0 - u),
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


@njit(cache=True, error_model="numpy", inline="always")
def ramped_travel(tau, speed, ramp):
    """(distance, speed, acceleration) after tau s of a motion whose speed rises from 0 to
    `speed` over `ramp` s as the quintic smoothstep: the integral of speed S(t / ramp)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= ramp:
        return speed * (0.5 * ramp + (tau - ramp)), speed, 0.0
    u = tau / ramp
    S, dS, _ = smoothstep(u)
    return speed * ramp * u ** 4 * (2.5 - 3.0 * u + u * u), speed * S, speed * dS / ramp


@njit(cache=True, error_model="numpy", inline="always")
def model_height(model, x):
    """phi of the model line (n_x, n_y, c) at the tool point x."""
    return model[0] * x[0] + model[1] * x[1] + model[2]


@njit(cache=True, error_model="numpy", inline="always")
def task_reference(settings, model, s, sd, sdd, d, dd, ddd, x, xd, xdd):
    """The tool pose and its rates at arc length s and height d on the model line.

    The nominal surface's point O + s t is projected onto the model line (n, c) and moved
    by d along n; so s keeps its meaning when the model is corrected."""
    n_x, n_y = model[0], model[1]
    t_x, t_y = settings[S_TANGENT], settings[S_TANGENT + 1]
    p_x = settings[S_ORIGIN] + s * t_x
    p_y = settings[S_ORIGIN + 1] + s * t_y
    h = n_x * p_x + n_y * p_y + model[2]
    along = n_x * t_x + n_y * t_y  # the nominal tangent's component along the model normal
    u_x, u_y = t_x - along * n_x, t_y - along * n_y  # its projection onto the model line
    x[0] = p_x - h * n_x + d * n_x
    x[1] = p_y - h * n_y + d * n_y
    x[2] = settings[S_PHI_TOOL]
    xd[0] = sd * u_x + dd * n_x
    xd[1] = sd * u_y + dd * n_y
    xd[2] = 0.0
    xdd[0] = sdd * u_x + ddd * n_x
    xdd[1] = sdd * u_y + ddd * n_y
    xdd[2] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def arc_length_of(settings, model, x):
    """The arc length s whose reference point on the model line (`task_reference` at d = 0)
    has the tool point x's position along that line."""
    n_x, n_y = model[0], model[1]
    t_x, t_y = settings[S_TANGENT], settings[S_TANGENT + 1]
    along = n_x * t_x + n_y * t_y
    u_x, u_y = t_x - along * n_x, t_y - along * n_y
    return (u_x * (x[0] - settings[S_ORIGIN]) + u_y * (x[1] - settings[S_ORIGIN + 1])) / \
        (u_x * t_x + u_y * t_y)


@njit(cache=True, error_model="numpy", inline="always")
def joint_reference(robot, q_warm, x, xd, xdd, J, Jd, pose, dq, q_des, qd_des, qdd_des):
    """q_des by two Newton steps of the inverse kinematics from q_warm (the last instant's,
    20 um away at 2 cm/s: quadratic convergence leaves nothing), then qd_des = J^-1 xd and
    qdd_des = J^-1 (xdd - Jdot qd_des); q_warm is updated. Square J (planar arms, n = 3)."""
    n = q_warm.shape[0]
    for _ in range(2):
        kin = rb.at(robot, q_warm)
        rb.tool_pose(robot, kin, q_warm, pose)
        rb.jacobian(robot, kin, q_warm, J)
        for i in range(3):
            dq[i] = x[i] - pose[i]
        solve3(J, dq, dq)
        for j in range(n):
            q_warm[j] += dq[j]
    kin = rb.at(robot, q_warm)
    rb.jacobian(robot, kin, q_warm, J)
    for j in range(n):
        q_des[j] = q_warm[j]
    solve3(J, xd, qd_des)
    rb.jacobian_dot(robot, kin, q_warm, qd_des, Jd)
    for i in range(3):
        acc = xdd[i]
        for j in range(n):
            acc -= Jd[i, j] * qd_des[j]
        dq[i] = acc
    solve3(J, dq, qdd_des)


@njit(cache=True, error_model="numpy", inline="always")
def touch_signal(phase, settings, lam_hat, height, k, T, free):
    """Whether this sample is a contact sample, from the estimates: lam_hat above its
    free-motion baseline by the threshold, or (if its threshold is > 0) the normal
    acceleration of the measured tool point, the second difference of its height above
    the model surface, above its threshold (the tool decelerated by a contact).

    The baseline (a first-order low-pass of lam_hat, time constant S_BASELINE_TIME)
    follows lam_hat while `free` (approach) and is frozen during touch, so that the
    detector sees the change lam_hat makes at the contact, not the bias that model error
    and joint friction give it in free motion (about 10 N under paper-realistic).
    Detection is armed S_DETECT_AFTER s after the start (the observer's transient and the
    approach's speed ramp are over)."""
    if k == 0:
        phase[P_BASE] = lam_hat
        phase[P_H1] = height
        phase[P_H2] = height
    accel = (height - 2.0 * phase[P_H1] + phase[P_H2]) / (T * T)
    phase[P_H2] = phase[P_H1]
    phase[P_H1] = height
    signal = lam_hat - phase[P_BASE]
    if free:
        phase[P_BASE] += min(1.0, T / settings[S_BASELINE_TIME]) * (lam_hat - phase[P_BASE])
    phase[P_SIGNAL] = signal
    phase[P_ACCEL] = accel
    if k * T < settings[S_DETECT_AFTER]:
        return False
    if signal > settings[S_THRESHOLD]:
        return True
    return settings[S_ACCEL_THRESHOLD] > 0.0 and accel > settings[S_ACCEL_THRESHOLD]


def glr_templates(history: int = GLR_HISTORY, onsets: int = GLR_ONSETS,
                  order: int = GLR_ORDER) -> np.ndarray:
    """(onsets, history) matched filters of the height test, oldest sample first.

    Row i is the template of a contact that began i + 1 samples before the newest one:
    (t - t0)^2 for t > t0, else 0 (a force step decelerates the tool by F t^2 / 2m, its
    normal position deviating quadratically from free motion), with its least-squares
    part along a polynomial trend of `order` in t projected out (the free-motion tracking
    error drifts slowly; that drift is not a contact), scaled so that row . template = 1.
    A row's dot product with the residuals is the least-squares amplitude of that
    deviation given an unknown trend; its square over its variance is the generalized
    likelihood ratio of a contact at that onset (Gaussian noise)."""
    j = np.arange(history, dtype=float) - (history - 1)  # 0 at the newest sample
    basis = np.vander(j / history, order + 1)
    project = np.eye(history) - basis @ np.linalg.pinv(basis)
    rows = np.zeros((onsets, history))
    for i in range(onsets):
        m = j + (i + 1)
        template = np.where(m > 0.0, m * m, 0.0)
        u = project @ template
        rows[i] = u / (template @ u)
    return rows


@njit(cache=True, error_model="numpy", inline="always")
def glr_signal(phase, settings, residual, k, T, learn, test, threshold):
    """Whether the measured tool height shows a contact: a generalized-likelihood-ratio
    test for a quadratic deviation (a force step) that began in the last GLR_ONSETS
    samples, against a linear drift of the free-motion tracking error.

    residual: the measured height above the model surface less the reference height (m);
    learn: free motion (approach), when each template's output variance is measured on
    line (a running mean of its square, time constant 0.1 s, from the first sample on:
    the noise level of these encoders, this arm and this controller); test: the
    approach reference moves at its constant speed (a reference that accelerates is
    tracked with an error the linear drift does not model). The statistic is the largest
    one-sided (the tool above where free motion would put it) output squared over its
    variance, floored at S_GLR_FLOOR^2; it is stored in P_GLR_STAT and compared with
    `threshold`."""
    H = GLR_HISTORY
    ring = phase[P_GLR_RING:P_GLR_RING + H]
    var = phase[P_GLR_VAR:P_GLR_VAR + GLR_ONSETS]
    slot = k % H
    ring[slot] = residual
    phase[P_GLR_STAT] = 0.0
    if k < H - 1:
        return False
    count = phase[P_GLR_COUNT]
    floor2 = settings[S_GLR_FLOOR] * settings[S_GLR_FLOOR]
    stat = 0.0
    gain = max(1.0 / (count + 1.0), min(1.0, T / 0.1))
    for i in range(GLR_ONSETS):
        row = S_GLR_U + i * H
        z = 0.0
        for j in range(H):  # row j is the sample H - 1 - j before the newest
            z += settings[row + j] * ring[(slot + 1 + j) % H]
        if test and count > 0.0 and z > 0.0:
            stat = max(stat, z * z / max(var[i], floor2))
        if learn:
            var[i] += gain * (z * z - var[i])
    if learn:
        phase[P_GLR_COUNT] = count + 1.0
    phase[P_GLR_STAT] = stat
    return stat > threshold


@njit(cache=True, error_model="numpy", inline="always")
def begin(phase, code, k):
    phase[P_CODE] = code
    phase[P_START] = k
    phase[P_SWITCH + code] = k


@njit(cache=True, error_model="numpy", inline="always")
def correct_offset(model, x):
    """Move the model line along its normal through the tool point x (the touch point)."""
    model[2] = -(model[0] * x[0] + model[1] * x[1])


@njit(cache=True, error_model="numpy", inline="always")
def line_fit(fit, frame, model, x, span):
    """Add the measured tool point x to the running least-squares line fit and, once the
    points span `span` m along the tangent, set the model line (n_x, n_y, c) to the fit.

    frame = (x0, y0, n_x, n_y): the touch point and the model normal when the slide began;
    u, v: the tool point's coordinates along and normal to that line, from x0. fit holds
    (count, sum u, sum v, sum uu, sum uv, max |u|)."""
    x0, y0, n_x, n_y = frame[0], frame[1], frame[2], frame[3]
    t_x, t_y = n_y, -n_x
    u = t_x * (x[0] - x0) + t_y * (x[1] - y0)
    v = n_x * (x[0] - x0) + n_y * (x[1] - y0)
    fit[0] += 1.0
    fit[1] += u
    fit[2] += v
    fit[3] += u * u
    fit[4] += u * v
    fit[5] = max(fit[5], abs(u))
    if fit[5] < span:
        return
    count = fit[0]
    mean_u, mean_v = fit[1] / count, fit[2] / count
    var = fit[3] / count - mean_u * mean_u
    if var <= 0.0:
        return
    b = (fit[4] / count - mean_u * mean_v) / var
    a = mean_v - b * mean_u
    norm = math.sqrt(1.0 + b * b)
    m_x, m_y = (n_x - b * t_x) / norm, (n_y - b * t_y) / norm  # the fitted line's normal
    p_x, p_y = x0 + a * n_x, y0 + a * n_y  # its point at u = 0
    model[0] = m_x
    model[1] = m_y
    model[2] = -(m_x * p_x + m_y * p_y)


def annotate(trace, n_done):
    """(phase codes (K,), lam_des (K,), reference height (K,), q_des (K, n)) of a run's
    first n_done instants from the controller's trace."""
    rows = trace[:n_done]
    return (rows[:, T_CODE].astype(np.int64), rows[:, T_LAM_DES].copy(),
            rows[:, T_HEIGHT].copy(), rows[:, T_Q:].copy())


def switch_times(codes, control_period) -> list:
    """[(phase name, start time s)] in the order the run went through them."""
    codes = np.asarray(codes)
    if codes.size == 0:
        return []
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    return [(NAMES[int(codes[k])], float(k * control_period)) for k in starts]
