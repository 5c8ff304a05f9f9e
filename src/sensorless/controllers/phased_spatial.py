"""`phased-hybrid` on arms in 3-D (URDF): approach, touch, press, slide, leave on a plane,
a sphere or a cylinder.

The phase machine of `sensorless.phases` and the laws of `phased` (free space: the paper's
law with the force loop off; in contact: eqs. 28-32 on the controller's own model
surface), with the references made on-line for a spatial arm. The tool point: on a plane

    p_des = q - (h(q) - d) n,    q = F + u(t),    R_des held (the task's start rotation)

(the nominal point projected onto the model plane, h its height above it, n its unit
normal), on a sphere or cylinder

    p_des = F + u(t) + (c - c_nominal) + d r(t)

(the nominal point moved with the model's centre or axis point c, r(t) the nominal
surface's unit normal at the task's point, its rates precomputed with the task), with F
the task's first point (the foot of the approach line), d the reference height of
approach, touch and the retreat (0 in contact), u(t) the task's displacement from its
first point on the slide's clock (0 before the slide, its last value after). q_des is the
task's posture-optimal inverse kinematics (`tasks_spatial._ik_iterate`: the pose's damped
least squares in the joint-range metric plus the posture's null-space step) from the last
instant's q_des, about 2-3 Newton steps per instant; qd_des and qdd_des its analytic
rates through the IK metric's pseudo-inverse. The retreat rises at `retreat_speed` after a
`ramp_time` speed ramp (`retreat_travel`).

The model surface is corrected at confirmation by its height at the measured touch point
FK(y) along its normal there (a plane's offset, a sphere's or cylinder's centre: exact,
phi(FK(y)) = 0 after), which corrects `surface.offset_error`; while sliding on a plane,
by the least-squares plane through the measured tool points (`plane_fit`: the path's
tilt, `surface.tilt_error_deg`, in the directions the path spans).
"""

from __future__ import annotations

import dataclasses
import math
from collections import namedtuple

import numpy as np
from numba import njit

from .. import phases as ph
from ..borrow import matrix
from ..errors import ConfigError, IncompatibleError
from ..kinds import implement, inline_into_callers
from ..robots import interface as rb
from ..surfaces import constraint_value, normal as surface_normal
from ..surfaces_spatial import Cylinder, Plane, Sphere
from ..tasks_spatial import _ik_iterate, _weighted_gram, differentiate, solve_spatial_path
from ..linalg import cholesky_in_place, cholesky_solve
from . import control
from .adaptive_hybrid import adaptive_hybrid_control, work_size as hybrid_work
from .phased import free_space_control

PhasedSpatial = namedtuple("PhasedSpatial", "params state work model settings slide phase "
                                            "trace p_obs scratch rot ik surface")

# the spatial part of the settings array, after the planar one's
S_FOOT = ph.N_SETTINGS  # 3: the approach line's foot on the nominal plane
S_DAMPING2 = S_FOOT + 3  # the IK's damping squared
S_ITERATIONS = S_FOOT + 4  # the IK's Newton steps per instant, at most
S_CURVED = S_FOOT + 5  # 1: a sphere or cylinder (the model corrected by translation)
S_CENTRE = S_FOOT + 6  # 3: a curved surface's nominal centre (axis point), its translation's origin
N_SETTINGS = S_FOOT + 9
# the spatial part of the phase array, after q_des (P_QW, n)
IK_ITERATIONS = 50
F_LAM = 9  # the slide's columns: displacement (3), its velocity (3), acceleration (3), lam_des,
F_NORMAL = 10  # then the nominal surface's unit normal at the slide's point (3), its rate (3)
# and its second rate (3)


# the plane fit's floats after the IK failures' count (`plane_fit`): count, the sums of
# u1, u2, v, u1 u1, u1 u2, u2 u2, u1 v, u2 v (9), the largest distance from the frame's
# origin, then the frame: origin x0 (3), normal n0 (3), tangents t1 (3), t2 (3)
FIT_SIZE = 22


def phase_size(n: int) -> int:
    """P_QW: q_des (n), then n spare floats, then the count of IK failures, then the
    plane fit (FIT_SIZE)."""
    return ph.P_QW + 2 * n + 1 + FIT_SIZE


def scratch_size(n: int, n_params: int, task_dim: int, pose_size: int) -> int:
    return (pose_size + task_dim * n + 36 + 12 + n + 3 + 3 * n + 3 * n + n * n_params
            + n_params + n_params + 1 + n + 18 + rb.work_size(n, task_dim, pose_size) + 16)


def build_spatial(config, prep):
    """The bundle of `phased-hybrid` for an arm in 3-D on one surface (PhasedHybridConfig's
    settings; the slide is the scenario's [task] on its own clock, the force its [force])."""
    from .adaptive_hybrid import build as build_hybrid
    from ..simulate import _observer_model_schedule

    sc, robot = prep.scenario, prep.robot
    _refuse_planar_only(config)
    model = _model_surface(prep)
    hybrid = build_hybrid(config, robot, prep.p_believed.copy(), 1)
    n, n_p = robot.n, len(robot.p_nominal)
    td, ps = rb.task_sizes(robot)
    T = sc.control_period
    task = sc.task
    steps = int(round(task.duration / T)) + 1
    tau = np.arange(steps) * T
    p, R = task.poses(model, tau)
    v, acc = differentiate(p, T)
    normal = np.array([model.gradient(x) for x in p])
    normal_d, normal_dd = differentiate(normal, T)
    slide = np.column_stack([p - p[0], v, acc, sc.force.values(tau), normal, normal_d,
                             normal_dd])
    settings = np.zeros(N_SETTINGS)
    _planar_settings(config, settings)
    settings[S_FOOT:S_FOOT + 3] = p[0]
    settings[S_DAMPING2] = 1e-6
    settings[S_ITERATIONS] = IK_ITERATIONS
    params = model.kernel_params().copy()
    if not isinstance(model, Plane):
        settings[S_CURVED] = 1.0
        settings[S_CENTRE:S_CENTRE + 3] = params[0:3]
    q_centre, weight = _posture(robot)
    phase = np.zeros(phase_size(n))
    phase[ph.P_SWITCH:ph.P_SWITCH + len(ph.NAMES)] = -1.0
    phase[ph.P_SWITCH + ph.APPROACH] = 0.0
    phase[ph.P_D] = config.start_height
    phase[ph.P_DA] = config.start_height
    phase[ph.P_QW:ph.P_QW + n] = initial_configuration(config, prep)
    p_obs = _observer_model_schedule(prep)[0].copy()
    return PhasedSpatial(hybrid.params, hybrid.state, hybrid.work, params, settings, slide,
                         phase, np.zeros((len(prep.t), ph.trace_width(n) + 3)), p_obs,
                         np.zeros(scratch_size(n, n_p, td, ps)),
                         np.ascontiguousarray(R[0].reshape(9)),
                         np.concatenate([q_centre, 1.0 / weight]),
                         type(model.bundle())(params))  # the model surface on `params`


def annotate(result, bundle):
    """The Result with the phase column and the on-line references from the trace: q_des,
    lam_des and the tool point's reference (x_des, y_des, z_des; the rotation is the task's
    held one, as the loop's own)."""
    import dataclasses

    n = np.shape(result.q)[1]
    codes, lam_des, _, columns = ph.annotate(bundle.trace, len(result.t))
    p_des = columns[:, n:n + 3]
    return dataclasses.replace(result, phase=codes, lam_des=lam_des, q_des=columns[:, :n],
                               x_des=p_des[:, 0].copy(), y_des=p_des[:, 1].copy(),
                               z_des=p_des[:, 2].copy())


# Settings of the planar phase machine that the one in 3-D does not run: the height test
# (touch is found from lam_hat and, if set, the normal acceleration) and leave's tangential
# hold. Their defaults are accepted (they describe the planar arms); another value is refused.
PLANAR_ONLY = ("glr_threshold", "glr_floor", "hold_gain")


def _refuse_planar_only(config):
    defaults = {f.name: f.default for f in dataclasses.fields(config)}
    for name in PLANAR_ONLY:
        if getattr(config, name) != defaults[name]:
            raise IncompatibleError(f"controller.{name}", getattr(config, name),
                                    "allowed on planar arms only (on an arm in 3-D, touch is "
                                    "found from lam_hat; leave it unset)")


def _planar_settings(config, settings):
    settings[ph.S_START_HEIGHT] = config.start_height
    settings[ph.S_SPEED] = config.approach_speed
    settings[ph.S_DEPTH] = config.approach_depth
    settings[ph.S_THRESHOLD] = config.touch_threshold
    settings[ph.S_SAMPLES] = config.touch_samples
    settings[ph.S_PRESS_TIME] = config.press_time
    settings[ph.S_LEAVE_TIME] = config.leave_time
    settings[ph.S_RETREAT_HEIGHT] = config.retreat_height
    settings[ph.S_RETREAT_SPEED] = config.retreat_speed
    settings[ph.S_RAMP_TIME] = config.ramp_time
    settings[ph.S_CORRECT] = 1.0 if config.correct_surface else 0.0
    settings[ph.S_BASELINE_TIME] = config.baseline_time
    settings[ph.S_ACCEL_THRESHOLD] = config.accel_threshold
    settings[ph.S_DETECT_AFTER] = config.detect_after
    settings[ph.S_SETTLE_TIME] = config.settle_time
    settings[ph.S_BLEND_TIME] = config.blend_time
    settings[ph.S_TOUCH_PUSH] = 1.0 if config.touch_push else 0.0
    settings[ph.S_SUBTRACT] = 1.0 if config.subtract_bias else 0.0
    settings[ph.S_FIT_SPAN] = config.fit_span


def _model_surface(prep):
    """The controller's model surface (the scenario's nominal one): a plane, sphere or
    cylinder (a groove's two constraints are not a task of one force)."""
    model = prep.model_surface if getattr(prep, "model_surface", None) is not None else prep.surface
    if not isinstance(model, (Plane, Sphere, Cylinder)):
        raise ConfigError("surface.kind", prep.scenario.surface.kind,
                          "phased-hybrid on an arm in 3-D runs on one surface (allowed: "
                          "'plane', 'sphere', 'cylinder')")
    return model


def _posture(robot):
    """(q_centre, weight) of the posture-optimal IK, as `tasks_spatial.spatial_references`."""
    limited = np.isfinite(robot.q_min) & np.isfinite(robot.q_max)
    low = np.where(limited, robot.q_min, -math.pi)
    high = np.where(limited, robot.q_max, math.pi)
    return 0.5 * (low + high), 1.0 / (high - low) ** 2


def initial_configuration(config, prep) -> np.ndarray:
    """q(0): at rest `start_height` above the model surface along its normal, over the task's
    first point, in the task's rotation; the posture-optimal IK from the task's q_des(0)."""
    model = _model_surface(prep)
    task = prep.scenario.task
    if getattr(task, "orientation", "held") != "held":  # the kernel holds R_des (rot)
        raise ConfigError("task.orientation", task.orientation,
                          "phased-hybrid holds the tool's start rotation (allowed: 'held')")
    p, R = task.poses(model, np.zeros(1))
    start = (p[0] + config.start_height * model.gradient(p[0]))[None, :].copy()
    q_centre, weight = _posture(prep.robot)
    q0 = np.empty((1, prep.robot.n))
    status, _ = solve_spatial_path(prep.robot.bundle(), start,
                                   np.ascontiguousarray(R[0].reshape(1, 9)),
                                   prep.references.q_des[0].copy(), q_centre, weight, 1e-6, q0,
                                   np.empty(1))
    if status != 0:
        raise ConfigError("controller.start_height", config.start_height,
                          "the start pose above the plane is out of the arm's reach (no "
                          "inverse kinematics solution converged)")
    return q0[0]


def _n_work(c):
    return hybrid_work(c.n, c.n_params, c.task_dim, c.pose_size, 1)


@implement(control, PhasedSpatial, work={
    "work": _n_work,
    "scratch": lambda c: scratch_size(c.n, c.n_params, c.task_dim, c.pose_size)})
def _control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
             qdd_des, lam_des, control_period, tau):
    inline_into_callers()
    phased_spatial_control(controller, robot, kin, y, qd_hat, z_hat, control_period, tau)




@njit(cache=True, error_model="numpy", inline="always")
def plane_frame(fit, model, x):
    """Start the plane fit at the measured tool point x: the frame's origin x0 = x, its
    normal n0 the model plane's, its tangents t1, t2 completing a right-handed basis."""
    for i in range(10):
        fit[i] = 0.0
    n_x, n_y, n_z = model[0], model[1], model[2]
    # t1: the coordinate axis least along n, made normal to n; t2 = n x t1
    if abs(n_x) <= abs(n_y) and abs(n_x) <= abs(n_z):
        a_x, a_y, a_z = 1.0, 0.0, 0.0
    elif abs(n_y) <= abs(n_z):
        a_x, a_y, a_z = 0.0, 1.0, 0.0
    else:
        a_x, a_y, a_z = 0.0, 0.0, 1.0
    dot = a_x * n_x + a_y * n_y + a_z * n_z
    t_x, t_y, t_z = a_x - dot * n_x, a_y - dot * n_y, a_z - dot * n_z
    norm = math.sqrt(t_x * t_x + t_y * t_y + t_z * t_z)
    t_x, t_y, t_z = t_x / norm, t_y / norm, t_z / norm
    frame = (x[0], x[1], x[2], n_x, n_y, n_z, t_x, t_y, t_z,
             n_y * t_z - n_z * t_y, n_z * t_x - n_x * t_z, n_x * t_y - n_y * t_x)
    for i in range(12):
        fit[10 + i] = frame[i]


@njit(cache=True, error_model="numpy", inline="always")
def plane_fit(fit, model, x, span):
    """Add the measured tool point x to the running least-squares plane fit and, once the
    points reach `span` m from the frame's origin, set the model plane to the fit.

    In the frame (`plane_frame`) the point is (u1, u2, v) = (t1, t2, n0) . (x - x0); the
    fit is v = a + b1 u1 + b2 u2 over all points so far, with the ridge span^2 / 12 (the
    variance of points spread evenly over `span`) added to the tangential covariance: a
    direction the path does not span (a wipe along one line spans one) keeps the model's
    slope, one it spans by far more than `span` gets the fit's. O(1) memory."""
    d_x, d_y, d_z = x[0] - fit[10], x[1] - fit[11], x[2] - fit[12]
    u1 = fit[16] * d_x + fit[17] * d_y + fit[18] * d_z
    u2 = fit[19] * d_x + fit[20] * d_y + fit[21] * d_z
    v = fit[13] * d_x + fit[14] * d_y + fit[15] * d_z
    fit[0] += 1.0
    fit[1] += u1
    fit[2] += u2
    fit[3] += v
    fit[4] += u1 * u1
    fit[5] += u1 * u2
    fit[6] += u2 * u2
    fit[7] += u1 * v
    fit[8] += u2 * v
    fit[9] = max(fit[9], math.sqrt(u1 * u1 + u2 * u2))
    if fit[9] < span:
        return
    count = fit[0]
    m1, m2, mv = fit[1] / count, fit[2] / count, fit[3] / count
    ridge = span * span / 12.0
    c11 = fit[4] / count - m1 * m1 + ridge
    c12 = fit[5] / count - m1 * m2
    c22 = fit[6] / count - m2 * m2 + ridge
    c1v = fit[7] / count - m1 * mv
    c2v = fit[8] / count - m2 * mv
    det = c11 * c22 - c12 * c12
    b1 = (c22 * c1v - c12 * c2v) / det
    b2 = (c11 * c2v - c12 * c1v) / det
    a = mv - b1 * m1 - b2 * m2
    # the fitted plane: normal (n0 - b1 t1 - b2 t2) / norm through x0 + a n0
    m_x = fit[13] - b1 * fit[16] - b2 * fit[19]
    m_y = fit[14] - b1 * fit[17] - b2 * fit[20]
    m_z = fit[15] - b1 * fit[18] - b2 * fit[21]
    norm = math.sqrt(m_x * m_x + m_y * m_y + m_z * m_z)
    m_x, m_y, m_z = m_x / norm, m_y / norm, m_z / norm
    p_x, p_y, p_z = fit[10] + a * fit[13], fit[11] + a * fit[14], fit[12] + a * fit[15]
    model[0] = m_x
    model[1] = m_y
    model[2] = m_z
    model[3] = -(m_x * p_x + m_y * p_y + m_z * p_z)


@njit(cache=True, error_model="numpy", inline="always")
def retreat_travel(tau, height, speed, ramp):
    """(distance, speed, acceleration, duration) of the retreat after tau s: its speed rises
    to `speed` over `ramp` s (the quintic smoothstep, `phases.ramped_travel`), holds, and
    falls to 0 over the last `ramp` s, so that `height` is covered in height / speed + ramp
    s (at most height / ramp when the height is too short to reach full speed). Unlike a
    single quintic over the whole height, the tool leaves the surface as fast for a 3 cm
    retreat as for a 5 mm one: the first millimetres take the same time."""
    speed = min(speed, height / ramp)
    duration = height / speed + ramp
    d1, v1, a1 = ph.ramped_travel(tau, speed, ramp)
    d2, v2, a2 = ph.ramped_travel(tau - (duration - ramp), speed, ramp)
    if tau >= duration:
        return height, 0.0, 0.0, duration
    return d1 - d2, v1 - v2, a1 - a2, duration


@njit(cache=True, error_model="numpy", inline="always")
def phased_spatial_control(controller, robot, kin, y, qd_hat, z_hat, T, tau):
    """One instant of the phase machine on the model surface: events, references, torque."""
    settings, phase, model, slide = (controller.settings, controller.phase,
                                     controller.surface.params,
                                     controller.slide)
    params, state, work, trace = controller.params, controller.state, controller.work, controller.trace
    n = y.shape[0]
    n_p = state.shape[0] - 1
    td = rb.task_dim(robot, y)
    ps = rb.pose_size(robot, y)
    w = controller.scratch
    o = 0
    x_meas = w[o:o + ps]; o += ps
    J = matrix(w[o:], td, n); o += td * n
    G = matrix(w[o:], 6, 6); o += 36
    x_ik = w[o:o + 12]; o += 12
    null = w[o:o + n]; o += n
    p_des = w[o:o + 3]; o += 3
    qr = w[o:o + n]; o += n
    qdr = w[o:o + n]; o += n
    qddr = w[o:o + n]; o += n
    a = w[o:o + n]; o += n
    b = w[o:o + n]; o += n
    c = w[o:o + n]; o += n
    Y = matrix(w[o:], n, n_p); o += n * n_p
    grad = w[o:o + n_p]; o += n_p
    e = w[o:o + 6]; o += 6
    yv = w[o:o + 6]; o += 6
    saved = w[o:o + n_p + 1]; o += n_p + 1
    tau_force = w[o:o + n]; o += n
    xd = w[o:o + 6]; o += 6
    xdd = w[o:o + 6]; o += 6
    jdqd = w[o:o + 6]; o += 6
    rwork = w[o:]
    surface = controller.surface  # the model surface, on the array `model`
    curved = settings[S_CURVED] > 0.0
    fitting = settings[ph.S_CORRECT] > 0.0 and not curved
    fit = phase[ph.P_QW + 2 * n + 1:ph.P_QW + 2 * n + 1 + FIT_SIZE]
    k = int(phase[ph.P_K])
    rb.tool_pose(robot, kin, y, x_meas)
    lam_hat = rb.force_from_disturbance(robot, surface, kin, y, controller.p_obs, z_hat, rwork)
    code = int(phase[ph.P_CODE])
    lam_contact = lam_hat - (phase[ph.P_BASE] if settings[ph.S_SUBTRACT] > 0.0 else 0.0)
    last = slide.shape[0] - 1
    # 1. events (as the planar machine, `phased.phased_control`)
    if code == ph.APPROACH or code == ph.TOUCH:
        contact = ph.touch_signal(phase, settings, lam_hat, constraint_value(surface, x_meas),
                                  k, T, code == ph.APPROACH)
        if code == ph.APPROACH and contact:
            phase[ph.P_ABOVE] = 1.0
            phase[ph.P_CONFIRMED] = 0.0
            ph.begin(phase, ph.TOUCH, k)
            code = ph.TOUCH
        elif code == ph.TOUCH and phase[ph.P_CONFIRMED] == 0.0:
            if contact:
                phase[ph.P_ABOVE] += 1.0
            else:
                phase[ph.P_ABOVE] = 0.0
                phase[ph.P_DA] = phase[ph.P_D]
                phase[ph.P_TA] = k
                phase[ph.P_CODE] = ph.APPROACH
                code = ph.APPROACH
        if code == ph.TOUCH and phase[ph.P_CONFIRMED] == 0.0 and \
                phase[ph.P_ABOVE] >= settings[ph.S_SAMPLES]:
            phase[ph.P_CONFIRMED] = 1.0
            if settings[ph.S_CORRECT] > 0.0:  # the surface is where the tool touched it
                height = constraint_value(surface, x_meas)
                phase[ph.P_D] -= height  # the approach reference unmoved
                phase[ph.P_DA] -= height
                # moved by height along its normal there: exact for all three kinds
                # (phi(x) = 0 after), the plane by its offset, the others by their centre
                n_x, n_y, n_z = surface_normal(surface, x_meas)
                if curved:
                    model[0] += height * n_x
                    model[1] += height * n_y
                    model[2] += height * n_z
                else:
                    model[3] = -(model[0] * x_meas[0] + model[1] * x_meas[1]
                                 + model[2] * x_meas[2])
        if code == ph.TOUCH and phase[ph.P_CONFIRMED] > 0.0 and \
                (k - phase[ph.P_START]) * T >= settings[ph.S_SETTLE_TIME]:
            phase[ph.P_LAM0] = lam_contact
            state[n_p] = 0.0
            ph.begin(phase, ph.PRESS, k)
            code = ph.PRESS
    elif code == ph.PRESS:
        if (k - phase[ph.P_START]) * T >= settings[ph.S_PRESS_TIME]:
            ph.begin(phase, ph.SLIDE, k)
            code = ph.SLIDE
            if fitting:
                plane_frame(fit, model, x_meas)
    elif code == ph.SLIDE:
        if fitting:  # the model plane from the tool's path (its offset and tilt)
            plane_fit(fit, model, x_meas, settings[ph.S_FIT_SPAN])
        if k - phase[ph.P_START] >= last:
            phase[ph.P_LAM0] = slide[last, F_LAM]
            phase[ph.P_STAGE] = 0.0
            ph.begin(phase, ph.LEAVE, k)
            code = ph.LEAVE
    if code == ph.LEAVE and phase[ph.P_STAGE] == 0.0 and \
            (k - phase[ph.P_START]) * T >= settings[ph.S_LEAVE_TIME]:
        phase[ph.P_STAGE] = 1.0
        phase[ph.P_D0] = constraint_value(surface, x_meas)
        phase[ph.P_T0] = k
    # 2. the reference: height d and its rates, slide row, force
    row = 0 if phase[ph.P_SWITCH + ph.SLIDE] < 0.0 else last
    moving = False  # the slide's rates apply (its row advances)
    d = 0.0
    dd = 0.0
    ddd = 0.0
    lam_des = 0.0
    force_loop = False
    if code == ph.APPROACH or (code == ph.TOUCH and settings[ph.S_TOUCH_PUSH] > 0.0):
        travel, v, acc = ph.ramped_travel((k - phase[ph.P_TA]) * T, settings[ph.S_SPEED],
                                          settings[ph.S_RAMP_TIME])
        d = phase[ph.P_DA] - travel
        dd = -v
        ddd = -acc
        if d < -settings[ph.S_DEPTH]:  # no surface found: hold at the deepest point
            d = -settings[ph.S_DEPTH]
            dd = 0.0
            ddd = 0.0
        phase[ph.P_D] = d
    elif code == ph.TOUCH:
        d = phase[ph.P_D]
    elif code == ph.PRESS:
        S, _, _ = ph.smoothstep((k - phase[ph.P_START]) * T / settings[ph.S_PRESS_TIME])
        lam0 = phase[ph.P_LAM0]
        lam_des = lam0 + (slide[0, F_LAM] - lam0) * S
        force_loop = True
    elif code == ph.SLIDE:
        row = int(k - phase[ph.P_START])
        moving = True
        lam_des = slide[row, F_LAM]
        force_loop = True
    elif code == ph.LEAVE and phase[ph.P_STAGE] == 0.0:
        S, _, _ = ph.smoothstep((k - phase[ph.P_START]) * T / settings[ph.S_LEAVE_TIME])
        lam_des = phase[ph.P_LAM0] * (1.0 - S)
        force_loop = True
    else:  # the retreat (at full speed after ramp_time, `retreat_travel`), then done
        height = settings[ph.S_RETREAT_HEIGHT]
        travel, v, acc, duration = retreat_travel((k - phase[ph.P_T0]) * T, height,
                                                  settings[ph.S_RETREAT_SPEED],
                                                  settings[ph.S_RAMP_TIME])
        d = phase[ph.P_D0] + travel
        dd = v
        ddd = acc
        if code == ph.LEAVE and (k - phase[ph.P_T0]) * T >= duration:
            ph.begin(phase, ph.DONE, k)
            code = ph.DONE
    if curved:  # the nominal point moved with the model, then d along its normal r
        for i in range(3):
            r, rd, rdd = slide[row, F_NORMAL + i], slide[row, F_NORMAL + 3 + i], \
                slide[row, F_NORMAL + 6 + i]
            if not moving:
                rd = 0.0
                rdd = 0.0
            p_des[i] = (settings[S_FOOT + i] + slide[row, i] + model[i] - settings[S_CENTRE + i]
                        + d * r)
            xd[i] = (slide[row, 3 + i] if moving else 0.0) + dd * r + d * rd
            xdd[i] = (slide[row, 6 + i] if moving else 0.0) + ddd * r + 2.0 * dd * rd + d * rdd
            xd[3 + i] = 0.0  # the rotation held
            xdd[3 + i] = 0.0
    else:  # the nominal point projected onto the model plane, then d along its normal
        for i in range(3):
            p_des[i] = settings[S_FOOT + i] + slide[row, i]
        h = constraint_value(surface, p_des)
        vn = 0.0  # the nominal rates' components along the model normal (0 untilted)
        an = 0.0
        if moving:
            for i in range(3):
                vn += model[i] * slide[row, 3 + i]
                an += model[i] * slide[row, 6 + i]
        for i in range(3):
            p_des[i] += (d - h) * model[i]
            xd[i] = (dd - vn) * model[i] + (slide[row, 3 + i] if moving else 0.0)
            xdd[i] = (ddd - an) * model[i] + (slide[row, 6 + i] if moving else 0.0)
            xd[3 + i] = 0.0  # the rotation held
            xdd[3 + i] = 0.0
    q_warm = phase[ph.P_QW:ph.P_QW + n]
    winv = controller.ik[n:2 * n]
    ok, _ = _ik_iterate(robot, p_des, controller.rot, q_warm, controller.ik[0:n], winv,
                        settings[S_DAMPING2], int(settings[S_ITERATIONS]), x_ik, J, G, e, yv,
                        null)
    if not ok:
        phase[ph.P_QW + 2 * n] += 1.0
    # qd_des = J# xd, qdd_des = J# (xdd - Jdot qd_des), J# = W^-1 J^T (J W^-1 J^T)^-1 the
    # IK's metric's pseudo-inverse (the posture's own rate, second order in the step, left
    # out): analytic rates, so that a jump of the position reference (the press's start,
    # the retreat's) makes no velocity spike
    kin_des = rb.at(robot, q_warm)
    rb.jacobian(robot, kin_des, q_warm, J)
    _weighted_gram(J, winv, n, settings[S_DAMPING2], G)
    cholesky_in_place(G)
    cholesky_solve(G, xd, yv)
    for j in range(n):
        acc = 0.0
        for i in range(6):
            acc += J[i, j] * yv[i]
        qdr[j] = winv[j] * acc
        qr[j] = q_warm[j]
    rb.jacobian_dot_qd(robot, kin_des, q_warm, qdr, jdqd)
    for i in range(6):
        e[i] = xdd[i] - jdqd[i]
    cholesky_solve(G, e, yv)
    for j in range(n):
        acc = 0.0
        for i in range(6):
            acc += J[i, j] * yv[i]
        qddr[j] = winv[j] * acc
    rb.at(robot, y)  # the shared kinematics back at the measured angles
    # 3. the torque (as the planar machine)
    if force_loop:
        adaptive_hybrid_control(params, state, work, robot, surface, kin, y, qd_hat,
                                lam_contact, qr, qdr, qddr, lam_des, T, tau)
    else:
        blend = 1.0
        if code == ph.LEAVE or code == ph.DONE:
            blend, _, _ = ph.smoothstep((k - phase[ph.P_T0]) * T / settings[ph.S_BLEND_TIME])
        if blend < 1.0:
            for i in range(n_p + 1):
                saved[i] = state[i]
            adaptive_hybrid_control(params, state, work, robot, surface, kin, y, qd_hat,
                                    lam_contact, qr, qdr, qddr, 0.0, T, tau_force)
            for i in range(n_p + 1):
                state[i] = saved[i]
        free_space_control(params, state, robot, kin, y, qd_hat, qr, qdr, qddr, T, a, b, c,
                           Y, grad, tau)
        if blend < 1.0:
            for i in range(n):
                tau[i] = blend * tau[i] + (1.0 - blend) * tau_force[i]
    if k < trace.shape[0]:
        row_out = trace[k]
        row_out[ph.T_LAM_DES] = lam_des
        row_out[ph.T_HEIGHT] = d if not force_loop else 0.0
        row_out[ph.T_S] = row
        row_out[ph.T_CODE] = code
        detecting = code == ph.APPROACH or code == ph.TOUCH
        row_out[ph.T_SIGNAL] = phase[ph.P_SIGNAL] if detecting else 0.0
        row_out[ph.T_ACCEL] = phase[ph.P_ACCEL] if detecting else 0.0
        for j in range(n):
            row_out[ph.T_Q + j] = qr[j]
        for i in range(3):  # after q_des: the on-line tool point's reference
            row_out[ph.T_Q + n + i] = p_des[i]
    phase[ph.P_K] = k + 1.0
