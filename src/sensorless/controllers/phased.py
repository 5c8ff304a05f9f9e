"""The paper's controller running a task of phases: approach, touch, press, slide, leave.

`phased-hybrid` is the adaptive hybrid law of eqs. (28)-(32) (`adaptive_hybrid`) inside the
phase machine of `sensorless.phases`: in free space (approach, touch, the retreat of leave,
done) the same law with the force loop off, i.e. Q = I and no force terms:

    e = q - q_des,  qd_r = qd_des - L e,  s = edot + L e,  qdd_r = qdd_des - L edot
    tau = -K_d s + Y(q, qd_hat, qd_r, qdd_r) p_hat,   p_hat' = -Gamma^-1 Y^T s   (32)

(full joint-space position control with the same adaptation); in contact (press, slide and
the force ramp of leave) eqs. (28)-(32) on the controller's own model of the surface, which
touch detection corrects. The references are made on-line, inside the compiled kernel, from
the phase's path on the model surface by inverse kinematics (Newton from the last
instant's q_des), since the switch times are known only when the events happen.

The controller does not use the loop's references nor the loop's surface: the loop's
surface is the plant's (the real one, which may differ from the model by
`surface.offset_error` / `surface.tilt_error_deg`), and lam_hat is recovered here from the
observer's z_hat with the model surface (eq. 25), so that nothing of the real surface's
geometry reaches the controller. Planar arms with n = 3 (a square task Jacobian) here;
arms in 3-D on a plane in `phased_spatial`.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .. import phases as ph
from .. import validate
from ..errors import ConfigError, IncompatibleError
from ..kinds import implement, inline_into_callers, register
from ..borrow import matrix
from ..robots import interface as rb
from ..surfaces import LineSurface
from . import control
from .adaptive_hybrid import AdaptiveHybridGains, adaptive_hybrid_control, work_size as hybrid_work

PhasedHybrid = namedtuple("PhasedHybrid", "params state work model settings slide phase trace "
                                          "p_obs scratch")


def scratch_size(n: int, n_params: int, task_dim: int, pose_size: int) -> int:
    """Floats of the phase machine's own scratch (IK, free-space law, force recovery)."""
    return (2 * task_dim * n + pose_size + 3 * 3 + 4 * n + 3 * n + n * n_params + n_params
            + pose_size + n_params + 1 + n + rb.work_size(n, task_dim, pose_size) + 16)


@register("controller", "phased-hybrid")
@dataclass(frozen=True)
class PhasedHybridConfig(AdaptiveHybridGains):
    """The adaptive hybrid controller (eqs. 28-32) running approach, touch, press, slide and
    leave (`sensorless.phases`). Gains as `adaptive-hybrid`. Lengths m, speeds m/s,
    forces N, times s. The slide is the scenario's [trajectory] from the touch point and
    its [force] profile on the slide's clock."""

    LABEL = "adaptive hybrid position/force with phases (approach, touch, press, slide, leave)"
    CONSTRAINTS = 1
    OWN_SURFACE_MODEL = True  # it may run on a plant whose surface differs from the model
    OWN_TASK = True  # it starts off the surface: only scenarios written for it

    kind: str = "phased-hybrid"
    start_height: float = field(default=0.03, metadata={"unit": "m", "range": "1e-4 to 1 (above the model surface, along its normal)"})
    approach_speed: float = field(default=0.02, metadata={"unit": "m/s", "range": "1e-4 to 1"})
    approach_depth: float = field(default=0.02, metadata={"unit": "m", "range": "0 to 1 (how far past the model surface the approach goes)"})
    touch_threshold: float = field(default=1.0, metadata={"unit": "N", "range": "> 0, at most 1e4 (lam_hat above its free-motion baseline)"})
    touch_samples: int = field(default=3, metadata={"unit": "samples", "range": "1 to 1000 (contact samples in a row that confirm a touch)"})
    baseline_time: float = field(default=0.05, metadata={"unit": "s", "range": "1e-3 to 10 (time constant of lam_hat's free-motion baseline)"})
    accel_threshold: float = field(default=0.0, metadata={"unit": "m/s^2", "range": "0 (off) or >= twice the encoders' noise floor, at most 1e4"})
    glr_threshold: float = field(default=30.0, metadata={"unit": "—", "range": "0 (off) or 10 to 1e4 (the height test's likelihood ratio, in units of its free-motion variance; planar arms only)"})
    glr_floor: float = field(default=1e-7, metadata={"unit": "m", "range": "1e-9 to 1e-3 (the floor of the height test's noise deviation; planar arms only)"})
    detect_after: float = field(default=0.25, metadata={"unit": "s", "range": "0 to 100 (detection armed after it)"})
    settle_time: float = field(default=0.1, metadata={"unit": "s", "range": "0 to 10 (touch to press)"})
    blend_time: float = field(default=0.02, metadata={"unit": "s", "range": "1e-3 to 10 (the force loop's fade-out in leave)"})
    touch_push: bool = field(default=True, metadata={"unit": "—", "range": "true or false (the approach reference moves on during touch)"})
    subtract_bias: bool = field(default=True, metadata={"unit": "—", "range": "true or false (lam_hat less its baseline in contact)"})
    press_time: float = field(default=0.3, metadata={"unit": "s", "range": "1e-3 to 100"})
    leave_time: float = field(default=0.02, metadata={"unit": "s", "range": "1e-3 to 100 (force ramp down)"})
    retreat_height: float = field(default=0.03, metadata={"unit": "m", "range": "1e-4 to 1"})
    retreat_speed: float = field(default=0.05, metadata={"unit": "m/s", "range": "1e-4 to 1 (peak speed of the retreat)"})
    hold_gain: float = field(default=30.0, metadata={"unit": "1/s", "range": "0 (off) to 100 (leave: the tangential reference corrected so that the measured tool point stays where leave began; planar arms only)"})
    ramp_time: float = field(default=0.05, metadata={"unit": "s", "range": "1e-3 to 10 (the approach's speed ramp)"})
    correct_surface: bool = field(default=True, metadata={"unit": "—", "range": "true or false (the model corrected from the touch and the slide)"})
    fit_span: float = field(default=0.005, metadata={"unit": "m", "range": "1e-4 to 1 (tangential span before the line fit corrects the model)"})

    def __post_init__(self):
        super().__post_init__()
        for name, low, high in (("start_height", 1e-4, 1.0), ("approach_speed", 1e-4, 1.0),
                                ("approach_depth", 0.0, 1.0), ("touch_threshold", 0.0, 1e4),
                                ("press_time", 1e-3, 100.0), ("leave_time", 1e-3, 100.0),
                                ("retreat_height", 1e-4, 1.0), ("retreat_speed", 1e-4, 1.0),
                                ("ramp_time", 1e-3, 10.0), ("fit_span", 1e-4, 1.0),
                                ("baseline_time", 1e-3, 10.0), ("accel_threshold", 0.0, 1e4),
                                ("detect_after", 0.0, 100.0), ("settle_time", 0.0, 10.0),
                                ("blend_time", 1e-3, 10.0), ("glr_threshold", 0.0, 1e4),
                                ("glr_floor", 1e-9, 1e-3), ("hold_gain", 0.0, 100.0)):
            validate.number(self, name, minimum=low, maximum=high,
                            allowed=f"allowed: from {low:g} to {high:g}")
        if self.touch_threshold <= 0.0:
            raise ConfigError("controller.touch_threshold", self.touch_threshold,
                              "allowed: a positive force, N")
        if 0.0 < self.glr_threshold < 10.0:
            raise ConfigError("controller.glr_threshold", self.glr_threshold,
                              "allowed: 0 (off) or from 10 to 1e4 (below 10, about 3 noise "
                              "deviations, free motion alone passes it)")
        validate.integer(self, "touch_samples", minimum=1, maximum=1000,
                         allowed="allowed: an integer from 1 to 1000")
        for name in ("correct_surface", "touch_push", "subtract_bias"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"controller.{name}", getattr(self, name),
                                  "allowed: true or false")

    def build(self, robot, p_hat0, constraints=1):
        raise IncompatibleError("controller.kind", self.kind,
                                "phased-hybrid is built from a prepared scenario (simulate)")

    def initial_configuration(self, prep) -> np.ndarray:
        """q(0): at rest `start_height` above the model surface, over the slide's start."""
        robot, model = prep.robot, _model_surface(prep)
        if getattr(robot, "spatial", False):  # an arm in 3-D on a plane
            from .phased_spatial import initial_configuration
            return initial_configuration(self, prep)
        if robot.n != 3:
            raise IncompatibleError("controller.kind", self.kind,
                                    "allowed on planar 3-joint arms (a square task Jacobian) and arms in 3-D")
        traj = prep.scenario.trajectory
        s0 = float(traj.arc_length(np.array([0.0]))[0][0])
        px, py = model.point(s0)
        n = model.J_phi_x
        return robot.ik(float(px) + self.start_height * n[0], float(py) + self.start_height * n[1],
                        math.radians(traj.phi_tool_deg), elbow=traj.elbow)

    def build_for(self, prep) -> PhasedHybrid:
        """The bundle for a prepared scenario (its robot, model surface, trajectory, force)."""
        from .adaptive_hybrid import build as build_hybrid
        from ..simulate import _observer_model_schedule

        sc, robot = prep.scenario, prep.robot
        if getattr(robot, "spatial", False):
            from .phased_spatial import build_spatial
            return build_spatial(self, prep)
        model = _model_surface(prep)
        self._check_accel_threshold(sc, robot)
        hybrid = build_hybrid(self, robot, prep.p_believed.copy(), 1)
        n, n_p = robot.n, len(robot.p_nominal)
        td, ps = rb.task_sizes(robot)
        T = sc.control_period
        traj = sc.trajectory
        duration = getattr(traj, "duration", None)
        steps = int(round((duration if duration else sc.duration) / T)) + 1
        tau = np.arange(steps) * T
        s, sd, sdd = traj.arc_length(tau)
        slide = np.column_stack([s - s[0], sd, sdd, sc.force.values(tau)])
        settings = np.zeros(ph.N_SETTINGS)
        settings[ph.S_START_HEIGHT] = self.start_height
        settings[ph.S_SPEED] = self.approach_speed
        settings[ph.S_DEPTH] = self.approach_depth
        settings[ph.S_THRESHOLD] = self.touch_threshold
        settings[ph.S_SAMPLES] = self.touch_samples
        settings[ph.S_PRESS_TIME] = self.press_time
        settings[ph.S_LEAVE_TIME] = self.leave_time
        settings[ph.S_RETREAT_HEIGHT] = self.retreat_height
        settings[ph.S_RETREAT_SPEED] = self.retreat_speed
        settings[ph.S_RAMP_TIME] = self.ramp_time
        settings[ph.S_CORRECT] = 1.0 if self.correct_surface else 0.0
        settings[ph.S_S0] = s[0]
        settings[ph.S_PHI_TOOL] = math.radians(traj.phi_tool_deg)
        settings[ph.S_ORIGIN:ph.S_ORIGIN + 2] = model.point(0.0)
        settings[ph.S_TANGENT:ph.S_TANGENT + 2] = model.tangent
        settings[ph.S_FIT_SPAN] = self.fit_span
        settings[ph.S_BASELINE_TIME] = self.baseline_time
        settings[ph.S_ACCEL_THRESHOLD] = self.accel_threshold
        settings[ph.S_DETECT_AFTER] = self.detect_after
        settings[ph.S_SETTLE_TIME] = self.settle_time
        settings[ph.S_BLEND_TIME] = self.blend_time
        settings[ph.S_TOUCH_PUSH] = 1.0 if self.touch_push else 0.0
        settings[ph.S_SUBTRACT] = 1.0 if self.subtract_bias else 0.0
        settings[ph.S_GLR_THRESHOLD] = self.glr_threshold
        settings[ph.S_GLR_FLOOR] = self.glr_floor
        settings[ph.S_HOLD_GAIN] = self.hold_gain
        settings[ph.S_GLR_U:ph.N_SETTINGS] = ph.glr_templates().ravel()
        phase = np.zeros(ph.phase_size(n))
        phase[ph.P_SWITCH:ph.P_SWITCH + len(ph.NAMES)] = -1.0
        phase[ph.P_SWITCH + ph.APPROACH] = 0.0
        phase[ph.P_D] = self.start_height
        phase[ph.P_DA] = self.start_height
        phase[ph.P_QW:ph.P_QW + n] = self.initial_configuration(prep)
        phase[ph.P_S] = s[0]
        p_obs = _observer_model_schedule(prep)[0].copy()
        return PhasedHybrid(hybrid.params, hybrid.state, hybrid.work,
                            model.bundle().params.copy(), settings, slide, phase,
                            np.zeros((len(prep.t), ph.trace_width(n))), p_obs,
                            np.zeros(scratch_size(n, n_p, td, ps)))

    def _check_accel_threshold(self, sc, robot):
        """Refuse an acceleration threshold below what the encoders' resolution alone
        gives the second difference of the tool height: 4 (lever x angle step) / T^2, with
        the lever the arm's reach and the step one count or three noise deviations (a
        quantised or noisy encoder would fire the detector in free motion)."""
        if self.accel_threshold == 0.0:
            return
        n = robot.n
        counts = np.broadcast_to(np.asarray(sc.sensing.counts_per_rev, float), (n,))
        noise = np.radians(np.broadcast_to(np.asarray(sc.sensing.noise_std_deg, float), (n,)))
        step = np.max(np.maximum(np.where(counts > 0, 2 * math.pi / np.where(counts > 0, counts, 1),
                                          0.0), 3.0 * noise))
        reach = float(np.sum(getattr(robot, "link_lengths", getattr(robot, "lengths", [1.0]))))
        floor = 4.0 * reach * step / sc.control_period ** 2
        if floor > 0.0 and self.accel_threshold < 2.0 * floor:
            raise ConfigError("controller.accel_threshold", self.accel_threshold,
                              f"below twice the encoders' noise floor of the normal acceleration "
                              f"({floor:.3g} m/s^2: one count or 3 noise deviations over the "
                              f"{reach:.2f} m reach, over T^2); allowed: 0 (off) or at least "
                              f"{2 * floor:.3g}")

    def annotate(self, result, bundle, robot):
        """The Result with the phase column and the on-line references from the trace:
        q_des, lam_des and the tool pose's reference (x_des, y_des, phi_tool_des: the
        robot's forward kinematics of q_des), so that the window table and the figures
        measure the errors against what the loop tracked, not the scenario's slide path."""
        import dataclasses

        from .phased_spatial import PhasedSpatial, annotate as annotate_spatial

        if isinstance(bundle, PhasedSpatial):
            return annotate_spatial(result, bundle)
        codes, lam_des, height, q_des = ph.annotate(bundle.trace, len(result.t))
        pose = np.array([robot.fk(q) for q in q_des]).reshape(-1, 3)
        return dataclasses.replace(result, phase=codes, lam_des=lam_des, q_des=q_des,
                                   x_des=pose[:, 0].copy(), y_des=pose[:, 1].copy(),
                                   phi_tool_des=pose[:, 2].copy())


def _model_surface(prep):
    return prep.model_surface if getattr(prep, "model_surface", None) is not None else prep.surface


def _n_work(c):
    return hybrid_work(c.n, c.n_params, c.task_dim, c.pose_size, 1)


@implement(control, PhasedHybrid, work={
    "work": _n_work,
    "scratch": lambda c: scratch_size(c.n, c.n_params, c.task_dim, c.pose_size)})
def _control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
             qdd_des, lam_des, control_period, tau):
    inline_into_callers()
    phased_control(controller, robot, kin, y, qd_hat, z_hat, control_period, tau)


@njit(cache=True, error_model="numpy", inline="always")
def free_space_control(params, state, robot, kin, y, qd_hat, q_des, qd_des, qdd_des, T,
                       qd_r, s, qdd_r, Y, grad, tau):
    """tau of eq. (31) with the force loop off (Q = I, no force terms), then p_hat by
    eq. (32); dF is left as it is."""
    n = y.shape[0]
    n_p = grad.shape[0]
    G = 2 * n + 2
    for j in range(n):
        L = params[n + j]
        e = y[j] - q_des[j]
        edot = qd_hat[j] - qd_des[j]
        qd_r[j] = qd_des[j] - L * e
        s[j] = edot + L * e
        qdd_r[j] = qdd_des[j] - L * edot
    K_off = G + n_p
    for i in range(n):
        acc = params[i] * s[i]
        for j in range(n):
            acc += params[K_off + i * n + j] * s[j]
        tau[i] = -acc
    rb.regressor_products(robot, kin, y, qd_hat, qd_r, qdd_r, state, s, Y, tau, grad)
    for c in range(n_p):
        state[c] -= T * params[G + c] * grad[c]


@njit(cache=True, error_model="numpy", inline="always")
def phased_control(controller, robot, kin, y, qd_hat, z_hat, T, tau):
    """One instant of the phase machine (`sensorless.phases`): events, references, torque."""
    settings, phase, model, slide = (controller.settings, controller.phase, controller.model,
                                     controller.slide)
    params, state, work, trace = controller.params, controller.state, controller.work, controller.trace
    n = y.shape[0]
    n_p = state.shape[0] - 1
    td = rb.task_dim(robot, y)
    ps = rb.pose_size(robot, y)
    w = controller.scratch
    o = 0
    J = matrix(w[o:], td, n); o += td * n
    Jd = matrix(w[o:], td, n); o += td * n
    pose = w[o:o + ps]; o += ps
    x = w[o:o + 3]; o += 3
    xd = w[o:o + 3]; o += 3
    xdd = w[o:o + 3]; o += 3
    dq = w[o:o + n]; o += n
    qr = w[o:o + n]; o += n
    qdr = w[o:o + n]; o += n
    qddr = w[o:o + n]; o += n
    a = w[o:o + n]; o += n
    b = w[o:o + n]; o += n
    c = w[o:o + n]; o += n
    Y = matrix(w[o:], n, n_p); o += n * n_p
    grad = w[o:o + n_p]; o += n_p
    x_meas = w[o:o + ps]; o += ps
    saved = w[o:o + n_p + 1]; o += n_p + 1
    tau_force = w[o:o + n]; o += n
    rwork = w[o:]
    surface = LineSurface(model)
    k = int(phase[ph.P_K])
    # the measured tool pose and the contact force from the estimates, on the model surface
    rb.tool_pose(robot, kin, y, x_meas)
    lam_hat = rb.force_from_disturbance(robot, surface, kin, y, controller.p_obs, z_hat, rwork)
    code = int(phase[ph.P_CODE])
    # in contact the force loop uses lam_hat less its free-motion bias (the baseline,
    # frozen since the touch began): model error and joint friction bias lam_hat, and
    # a force loop on the raw estimate presses by that bias less than it is asked to
    lam_contact = lam_hat - (phase[ph.P_BASE] if settings[ph.S_SUBTRACT] > 0.0 else 0.0)
    # 1. events
    if code == ph.APPROACH or code == ph.TOUCH:
        height = ph.model_height(model, x_meas)
        contact = ph.touch_signal(phase, settings, lam_hat, height, k, T, code == ph.APPROACH)
        if settings[ph.S_GLR_THRESHOLD] > 0.0:
            # the height test, while the approach reference moves at its constant speed
            # (past its ramp, short of the depth limit) and in its last instant's reference
            steady = (k - phase[ph.P_TA]) * T >= settings[ph.S_RAMP_TIME] and \
                phase[ph.P_D] > -settings[ph.S_DEPTH]
            armed = k * T >= settings[ph.S_DETECT_AFTER]
            learn = steady and code == ph.APPROACH and k * T >= 0.5 * settings[ph.S_DETECT_AFTER]
            # hysteresis: a touch begun holds while the statistic stays above half the
            # threshold (near the threshold its noise would reject a real contact)
            threshold = settings[ph.S_GLR_THRESHOLD] * (1.0 if code == ph.APPROACH else 0.5)
            if ph.glr_signal(phase, settings, height - phase[ph.P_D], k, T, learn,
                             steady and armed, threshold):
                contact = True
        if code == ph.APPROACH and contact:  # stop the approach reference where it is
            phase[ph.P_ABOVE] = 1.0
            phase[ph.P_CONFIRMED] = 0.0
            ph.begin(phase, ph.TOUCH, k)
            code = ph.TOUCH
        elif code == ph.TOUCH and phase[ph.P_CONFIRMED] == 0.0:
            if contact:
                phase[ph.P_ABOVE] += 1.0
            else:  # rejected: approach again (from the held point, or on as it went)
                phase[ph.P_ABOVE] = 0.0
                if settings[ph.S_TOUCH_PUSH] == 0.0:
                    phase[ph.P_DA] = phase[ph.P_D]
                    phase[ph.P_TA] = k
                phase[ph.P_CODE] = ph.APPROACH
                code = ph.APPROACH
        if code == ph.TOUCH and phase[ph.P_CONFIRMED] == 0.0 and \
                phase[ph.P_ABOVE] >= settings[ph.S_SAMPLES]:
            phase[ph.P_CONFIRMED] = 1.0
            if settings[ph.S_CORRECT] > 0.0:  # the surface is where the tool touched it
                # the approach reference re-expressed on the corrected model (unmoved)
                height = ph.model_height(model, x_meas)
                phase[ph.P_D] -= height
                phase[ph.P_DA] -= height
                ph.correct_offset(model, x_meas)
            phase[ph.P_FRAME] = x_meas[0]
            phase[ph.P_FRAME + 1] = x_meas[1]
        if code == ph.TOUCH and phase[ph.P_CONFIRMED] > 0.0 and \
                (k - phase[ph.P_START]) * T >= settings[ph.S_SETTLE_TIME]:
            phase[ph.P_LAM0] = lam_contact
            state[n_p] = 0.0  # dF starts from zero
            ph.begin(phase, ph.PRESS, k)
            code = ph.PRESS
    elif code == ph.PRESS:
        if (k - phase[ph.P_START]) * T >= settings[ph.S_PRESS_TIME]:
            phase[ph.P_FRAME + 2] = model[0]
            phase[ph.P_FRAME + 3] = model[1]
            ph.begin(phase, ph.SLIDE, k)
            code = ph.SLIDE
    elif code == ph.SLIDE:
        if k - phase[ph.P_START] >= slide.shape[0] - 1:
            phase[ph.P_LAM0] = slide[slide.shape[0] - 1, 3]
            phase[ph.P_STAGE] = 0.0
            phase[ph.P_HOLD_S] = ph.arc_length_of(settings, model, x_meas)
            phase[ph.P_HOLD_C] = 0.0
            phase[ph.P_S_LEAVE] = phase[ph.P_S]
            ph.begin(phase, ph.LEAVE, k)
            code = ph.LEAVE
    if code == ph.LEAVE and phase[ph.P_STAGE] == 0.0 and \
            (k - phase[ph.P_START]) * T >= settings[ph.S_LEAVE_TIME]:
        phase[ph.P_STAGE] = 1.0  # the force is down: force loop off, retreat from here
        phase[ph.P_D0] = ph.model_height(model, x_meas)
        phase[ph.P_T0] = k
    # 2. the reference of this instant: arc length, height and force
    s_ref = phase[ph.P_S]
    sd = 0.0
    sdd = 0.0
    d = 0.0
    dd = 0.0
    ddd = 0.0
    lam_des = 0.0
    force_loop = False
    if (code == ph.LEAVE or code == ph.DONE) and settings[ph.S_HOLD_GAIN] > 0.0:
        # the tangential hold: the reference arc length integrates the measured tool
        # point's drift from where leave began, so that the position loop's error along
        # the surface (the joints' Coulomb friction over the loop's stiffness K_d L, or
        # the release of the contact force) is wound out instead of left as a shift
        drift = ph.arc_length_of(settings, model, x_meas) - phase[ph.P_HOLD_S]
        phase[ph.P_HOLD_C] -= T * settings[ph.S_HOLD_GAIN] * drift
        s_ref = phase[ph.P_S_LEAVE] + phase[ph.P_HOLD_C]
        sd = -settings[ph.S_HOLD_GAIN] * drift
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
        d = phase[ph.P_D]  # held where the touch began
    elif code == ph.PRESS:
        S, _, _ = ph.smoothstep((k - phase[ph.P_START]) * T / settings[ph.S_PRESS_TIME])
        lam0 = phase[ph.P_LAM0]
        lam_des = lam0 + (slide[0, 3] - lam0) * S
        force_loop = True
    elif code == ph.SLIDE:
        row = int(k - phase[ph.P_START])
        s_ref = settings[ph.S_S0] + slide[row, 0]
        sd = slide[row, 1]
        sdd = slide[row, 2]
        lam_des = slide[row, 3]
        force_loop = True
        if settings[ph.S_CORRECT] > 0.0:
            ph.line_fit(phase[ph.P_FIT:ph.P_FIT + 6], phase[ph.P_FRAME:ph.P_FRAME + 4], model,
                        x_meas, settings[ph.S_FIT_SPAN])
    elif code == ph.LEAVE and phase[ph.P_STAGE] == 0.0:
        S, _, _ = ph.smoothstep((k - phase[ph.P_START]) * T / settings[ph.S_LEAVE_TIME])
        lam_des = phase[ph.P_LAM0] * (1.0 - S)
        force_loop = True
    else:  # the retreat of leave, then done: position control
        # a quintic rise by the retreat height whose peak speed is the retreat speed
        # (1.875 height / time): it starts and ends at rest, so that done begins smoothly
        height = settings[ph.S_RETREAT_HEIGHT]
        duration = 1.875 * height / settings[ph.S_RETREAT_SPEED]
        S, dS, ddS = ph.smoothstep((k - phase[ph.P_T0]) * T / duration)
        d = phase[ph.P_D0] + height * S
        dd = height * dS / duration
        ddd = height * ddS / (duration * duration)
        if code == ph.LEAVE and (k - phase[ph.P_T0]) * T >= duration:
            ph.begin(phase, ph.DONE, k)
            code = ph.DONE
    phase[ph.P_S] = s_ref
    ph.task_reference(settings, model, s_ref, sd, sdd, d, dd, ddd, x, xd, xdd)
    ph.joint_reference(robot, phase[ph.P_QW:ph.P_QW + n], x, xd, xdd, J, Jd, pose, dq, qr,
                       qdr, qddr)
    # 3. the torque
    if force_loop:
        adaptive_hybrid_control(params, state, work, robot, surface, kin, y, qd_hat,
                                lam_contact, qr, qdr, qddr, lam_des, T, tau)
    else:
        blend = 1.0
        if code == ph.LEAVE or code == ph.DONE:  # the force loop fades out after leave's ramp
            blend, _, _ = ph.smoothstep((k - phase[ph.P_T0]) * T / settings[ph.S_BLEND_TIME])
        if blend < 1.0:
            # the hybrid law's torque at lam_des = 0 with its state frozen (p_hat and dF
            # restored: only the free-space law adapts), faded out over blend_time, so that
            # its force integral's torque mu J_phi^T dF does not drop in one step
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
        row_out[ph.T_S] = s_ref
        row_out[ph.T_CODE] = code
        detecting = code == ph.APPROACH or code == ph.TOUCH
        row_out[ph.T_SIGNAL] = phase[ph.P_SIGNAL] if detecting else 0.0
        row_out[ph.T_ACCEL] = phase[ph.P_ACCEL] if detecting else 0.0
        row_out[ph.T_MEASURED] = ph.model_height(model, x_meas)
        row_out[ph.T_GLR] = phase[ph.P_GLR_STAT] if detecting else 0.0
        for j in range(n):
            row_out[ph.T_Q + j] = qr[j]
    phase[ph.P_K] = k + 1.0
