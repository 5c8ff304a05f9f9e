"""`simulate(scenario) -> Result`: resolve a scenario and run the compiled closed loop.

The loop itself is `loop.closed_loop` (its docstring states the order sample -> observe ->
control -> hold); this module turns the scenario's dataclasses into the loop's arrays,
validates what needs physics to validate, and packs the logs into a `Result`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import controllers, observers
from .config import Scenario
from .errors import ConfigError, IncompatibleError, nonnegative_per_joint
from .loop import ADAPTIVE, CONTACT_FORCE, JOINT_SPEED, NON_FINITE, OK, closed_loop, empty_stats
from .metrics import SPEC_WINDOWS
from .plant import plant_params
from .results import Result
from .robots import get_robot
from .surfaces import InclinedLine
from .trajectories import build_references, poses

OBSERVER_MODELS = ("true", "nominal", "adaptive")
CONTACT_MODELS = ("rigid", "compliant")
ENGINES = ("builtin", "mujoco")  # "mujoco": the plant in MuJoCo, module mujoco_plant
ORACLE_NAME = "oracle"


def changed_parameters(p, change) -> np.ndarray:
    """The plant's p after the Fig. 4 change: p1, p3, ... x odd_factor; p2, p4, ... x even."""
    factors = np.where(np.arange(len(p)) % 2 == 0, change.odd_factor, change.even_factor)
    return np.asarray(p, float) * factors


def perturbed_parameters(p, model_error) -> np.ndarray:
    """p with each entry scaled by (1 + relative u), u ~ U[-1, 1] seeded (model mismatch)."""
    if model_error.relative == 0.0:
        return np.asarray(p, float).copy()
    rng = np.random.default_rng(model_error.seed)
    return np.asarray(p, float) * (1.0 + model_error.relative * rng.uniform(-1.0, 1.0, len(p)))


@dataclass(frozen=True, slots=True)
class Prepared:
    """A scenario resolved into what the loop needs (state arrays are made per run).

    Batch runs hold one per member until it has run, so it stays small: with `shared`,
    the robot, surface, references and parameter schedule are shared between members.
    """

    scenario: Scenario
    robot: object
    surface: InclinedLine
    t: np.ndarray
    references: object
    p_schedule: np.ndarray
    change_step: int
    p_believed: np.ndarray  # the observer's and controller's starting model


def _positive(path, value, allowed="allowed: a positive number"):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(path, value, allowed)


def _nonnegative(path, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ConfigError(path, value, "allowed: a finite number >= 0")


def _within(path, value, low, high, unit):
    """ConfigError unless low <= value <= high: every number is bounded before it becomes
    a step count or an array (1e306 would overflow on the way)."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high):
        raise ConfigError(path, value, f"allowed: from {low:g} to {high:g} {unit}")


def _check_periods(scenario):
    _positive("duration", scenario.duration, "allowed: a positive number of seconds")
    _positive("control_period", scenario.control_period, "allowed: a positive number of seconds")
    _within("control_period", scenario.control_period, MIN_TIME, 1.0, "s")
    if scenario.control_period > scenario.duration:  # the period is <= 1 s: the duration is short
        raise ConfigError("duration", scenario.duration,
                          f"allowed: at least one control period ({scenario.control_period:g} s)")
    periods = scenario.duration / scenario.control_period
    if not periods <= MAX_SAMPLES:  # before round(): 1e306 periods would overflow it
        raise ConfigError("duration", scenario.duration,
                          f"allowed: at most {MAX_SAMPLES:.0e} control periods of "
                          f"{scenario.control_period:g} s in one run; this is {periods:.3g}")
    if abs(periods - round(periods)) > 1e-6:
        raise ConfigError("duration", scenario.duration,
                          f"allowed: a whole number of control periods ({scenario.control_period:g} s); "
                          f"this is {periods:.6g}")
    substeps = scenario.plant.substeps
    if not (isinstance(substeps, int) and 1 <= substeps <= 10000):
        raise ConfigError("plant.substeps", substeps,
                          "allowed: a whole number from 1 to 10000 of plant steps per control "
                          "period (the control period must be a whole multiple of the plant step)")


def _check_plant(scenario, robot):
    plant = scenario.plant
    _positive("plant.baumgarte", plant.baumgarte, "allowed: a positive rate in 1/s")
    _positive("plant.max_joint_speed", plant.max_joint_speed)
    _positive("plant.max_force", plant.max_force)
    _within("plant.joint_friction_speed", plant.joint_friction_speed, MIN_SPEED, 1e3, "rad/s")
    coulomb = nonnegative_per_joint("plant.joint_coulomb", plant.joint_coulomb, robot.n, "N m")
    if np.any(coulomb > MAX_TORQUE):
        raise ConfigError("plant.joint_coulomb", list(plant.joint_coulomb),
                          f"allowed: {robot.n} numbers from 0 to {MAX_TORQUE:g} N m")
    if plant.engine not in ENGINES:
        raise ConfigError("plant.engine", plant.engine, f"allowed: {', '.join(ENGINES)}")
    contact = plant.contact
    if contact.model not in CONTACT_MODELS:
        raise ConfigError("plant.contact.model", contact.model, f"allowed: {', '.join(CONTACT_MODELS)}")
    _positive("plant.contact.stiffness", contact.stiffness, "allowed: a positive stiffness in N/m")
    _nonnegative("plant.contact.damping", contact.damping)
    _nonnegative("plant.contact.friction_coefficient", contact.friction_coefficient)
    _nonnegative("plant.contact.viscous_friction", contact.viscous_friction)
    _within("plant.contact.friction_velocity", contact.friction_velocity, MIN_SPEED, 1e3, "m/s")
    change = plant.parameter_change
    if change.time >= 0:  # negative: never
        _within("plant.parameter_change.time", change.time, 0.0, 1e9, "s (or negative: never)")
    for name in ("odd_factor", "even_factor"):
        _positive(f"plant.parameter_change.{name}", getattr(change, name))
        _within(f"plant.parameter_change.{name}", getattr(change, name), 1e-3, 1e3, "(a factor)")


# Largest (rate x plant step) the explicit RK4 plant is allowed: oscillatory modes need
# accuracy (about 12 steps per period of oscillation), purely dissipative ones only
# stability (RK4's real-axis limit is 2.785; 2 leaves a margin).
MAX_OSCILLATORY_STEP = 0.5
MAX_DISSIPATIVE_STEP = 2.0
MAX_SAMPLES = 2_000_000  # control periods per run (the logs take ~300 bytes per period)
# Bounds on numbers with no physical limit of their own, far beyond any arm but small
# enough that squares, products and step counts stay finite.
MIN_TIME = 1e-9  # s: a control period, a rise time or a period of the force profile
MIN_SPEED = 1e-9  # m/s or rad/s: smoothing speeds of the friction models (divided by)
MAX_LENGTH = 100.0  # m: surface offset, path start and length (the A465 reaches ~0.7 m)
MAX_TORQUE = 1e6  # N m: joint friction
MAX_FORCE = 1e6  # N: the values of the force profile
MAX_DEFLECTION = 0.1  # m: how far a compliant surface may start pressed in, lam_des(0) / k


def _stiff_rates(scenario, robot, surface, q_path, p, lam_max):
    """The plant's fastest linearised modes: (rate 1/s, oscillatory?, field, what) tuples.

    Evaluated at the lightest effective masses along the reference path q_path.
    """
    plant, contact = scenario.plant, scenario.plant.contact
    H_inv = np.linalg.inv(np.array([robot.H(q, p) for q in q_path]))  # (poses, n, n)
    J = np.array([robot.jacobian(q) for q in q_path])  # (poses, 3, n)
    J_phi = surface.J_phi_x @ J
    J_t = np.append(surface.tangent, 0.0) @ J
    normal_mass = float(np.min(1.0 / np.einsum("ki,kij,kj->k", J_phi, H_inv, J_phi)))
    tangent_mass = float(np.min(1.0 / np.einsum("ki,kij,kj->k", J_t, H_inv, J_t)))
    joint_inertia = np.min(1.0 / np.diagonal(H_inv, axis1=1, axis2=2), axis=0)
    rates = []
    if contact.model == "compliant":
        # roots of m s^2 + b s + k: |s| = omega if underdamped, else the fast real root
        roots = np.roots([normal_mass, contact.damping, contact.stiffness])
        oscillatory = bool(np.any(np.abs(roots.imag) > 0))
        rates.append((float(np.max(np.abs(roots))), oscillatory, "plant.contact.stiffness",
                      f"the compliant contact (k = {contact.stiffness:g} N/m, b = {contact.damping:g} "
                      f"N s/m, effective mass {normal_mass:.2f} kg)"))
    else:
        rates.append((plant.baumgarte, False, "plant.baumgarte",
                      f"the Baumgarte stabilisation (rate {plant.baumgarte:g} 1/s)"))
    # the tanh-smoothed Coulomb force behaves like a viscous one of slope mu lam / v_s
    slope = (contact.viscous_friction
             + contact.friction_coefficient * lam_max / contact.friction_velocity)
    if slope > 0:
        rates.append((slope / tangent_mass, False, "plant.contact.friction_velocity",
                      f"the surface friction (slope {slope:.3g} N s/m on an effective mass of "
                      f"{tangent_mass:.2f} kg)"))
    coulomb = np.asarray(plant.joint_coulomb, float) / plant.joint_friction_speed
    if np.any(coulomb > 0):
        j = int(np.argmax(coulomb / joint_inertia))
        rates.append((float(coulomb[j] / joint_inertia[j]), False, "plant.joint_friction_speed",
                      f"the joint {j + 1} Coulomb friction (slope {coulomb[j]:.3g} N m s/rad on "
                      f"{joint_inertia[j]:.3g} kg m^2)"))
    return rates


def _check_contact_resolution(scenario, robot, surface, q_path, p, lam_max):
    """The plant step must resolve the stiffest element of the plant (see _stiff_rates)."""
    h = scenario.control_period / scenario.plant.substeps
    for rate, oscillatory, field, what in _stiff_rates(scenario, robot, surface, q_path, p, lam_max):
        bound = MAX_OSCILLATORY_STEP if oscillatory else MAX_DISSIPATIVE_STEP
        if not rate * h <= bound:  # also catches an infinite or NaN rate
            need = rate * scenario.control_period / bound
            fix = (f"use plant.substeps >= {math.ceil(need)} (or soften {field})" if need <= 10000
                   else f"no plant.substeps up to 10000 resolves it: soften {field}")
            raise ConfigError("plant.substeps", scenario.plant.substeps,
                              f"too few for {what}: its rate {rate:.3g} 1/s times the plant step "
                              f"{h:.3g} s exceeds {bound:g}; {fix}")


def _check_gpi_speed(scenario):
    """|1 + T p| < 1 (forward Euler, see observers.gpi) needs |p| T < 2 for every pole p:
    refuse faster poles before designing with them (their polynomial would overflow)."""
    obs, T = scenario.observer, scenario.control_period
    if obs.kind != "gpi" or obs.gains is not None:
        return
    field, given = (("observer.poles", list(obs.poles)) if obs.poles is not None
                    else ("observer.omega0", obs.omega0))
    magnitudes = np.abs(np.asarray(obs.poles if obs.poles is not None else [obs.omega0], float))
    if np.any(magnitudes * T >= 2.0):
        raise ConfigError(field, given,
                          f"too fast for the control period {T:g} s: |pole| x T = "
                          f"{float(np.max(magnitudes)) * T:.3g} >= 2, so the forward-Euler observer "
                          "is unstable (slow the poles or shorten the period)")


def prepare(scenario: Scenario, *, shared: dict | None = None) -> Prepared:
    """Validate the physics of a scenario and build its references and parameter models.

    `shared`: a dict in which scenarios that follow the same path (robot, surface,
    trajectory, force profile, timing) share their references and the plant checks along
    it, as batch runs do; its arrays are read by the loop, never written. None: no reuse.
    """
    robot = _reuse(shared, ("robot", scenario.robot), lambda: get_robot(scenario.robot))
    _check_periods(scenario)
    _check_plant(scenario, robot)
    if scenario.surface.kind != "inclined-line":
        raise ConfigError("surface.kind", scenario.surface.kind, "allowed: 'inclined-line'")
    if not 0.0 < scenario.surface.angle_deg < 180.0:
        raise ConfigError("surface.angle_deg", scenario.surface.angle_deg, "allowed: 0 < angle < 180 degrees")
    _within("surface.offset", scenario.surface.offset, -MAX_LENGTH, MAX_LENGTH, "m")
    _within("trajectory.s_start", scenario.trajectory.s_start, -MAX_LENGTH, MAX_LENGTH, "m")
    _within("trajectory.length", scenario.trajectory.length, -MAX_LENGTH, MAX_LENGTH, "m")
    if scenario.force.kind != "paper-eq47":
        raise ConfigError("force.kind", scenario.force.kind, "allowed: 'paper-eq47'")
    traj = scenario.trajectory
    _positive("trajectory.duration", traj.duration, "allowed: a positive number of seconds")
    if not scenario.control_period <= traj.duration <= 1e9:
        raise ConfigError("trajectory.duration", traj.duration,
                          f"allowed: from one control period ({scenario.control_period:g} s) to 1e9 s")
    _positive("force.rise_time", scenario.force.rise_time, "allowed: a positive number of seconds")
    _positive("force.period", scenario.force.period, "allowed: a positive number of seconds")
    _within("force.rise_time", scenario.force.rise_time, MIN_TIME, 1e9, "s")
    for name in ("base", "rise", "amplitude", "final"):
        _within(f"force.{name}", getattr(scenario.force, name), -MAX_FORCE, MAX_FORCE, "N")
    _within("force.period", scenario.force.period, MIN_TIME, 1e9, "s")
    if traj.elbow not in ("up", "down"):
        raise ConfigError("trajectory.elbow", traj.elbow, "allowed: 'up' or 'down'")
    obs, ctrl = scenario.observer, scenario.controller
    if obs.kind not in observers.REGISTRY and obs.kind != ORACLE_NAME:
        raise ConfigError("observer.kind", obs.kind,
                          f"allowed: {', '.join([*observers.REGISTRY, ORACLE_NAME])}")
    if obs.model not in OBSERVER_MODELS:
        raise ConfigError("observer.model", obs.model, f"allowed: {', '.join(OBSERVER_MODELS)}")
    _check_gpi_speed(scenario)
    if ctrl.kind not in controllers.REGISTRY:
        raise ConfigError("controller.kind", ctrl.kind, f"allowed: {', '.join(controllers.REGISTRY)}")
    if obs.model == "adaptive" and not controllers.REGISTRY[ctrl.kind].adapts:
        raise IncompatibleError("observer.model", obs.model,
                                f"'adaptive' needs an adaptive controller; '{ctrl.kind}' does not adapt")
    relative = scenario.model_error.relative
    if not (math.isfinite(relative) and 0.0 <= relative < 1.0):
        raise ConfigError("model_error.relative", relative, "allowed: a number from 0 to below 1")
    seed = scenario.model_error.seed
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError("model_error.seed", seed, "allowed: an integer from 0 to 2**63 - 1 "
                                                    "(a TOML integer)")

    n_steps = int(round(scenario.duration / scenario.control_period)) + 1
    surface = _reuse(shared, ("surface", scenario.surface), lambda: InclinedLine(
        scenario.surface.angle_deg, scenario.surface.offset))
    path_key = (scenario.robot, n_steps, scenario.control_period, scenario.surface, traj,
                scenario.force)
    references = _reuse(shared, ("references", path_key), lambda: build_references(
        robot, surface, traj, scenario.force, np.arange(n_steps) * scenario.control_period,
        elbow=traj.elbow))
    t = references.t

    change = scenario.plant.parameter_change
    p_schedule = _reuse(shared, ("parameter schedule", scenario.robot, change),
                        lambda: _parameter_schedule(robot, change))
    p_before, p_after = p_schedule
    # a change after the end never happens: its step is capped before it becomes an int
    steps_to_change = change.time / scenario.control_period - 1e-9
    change_step = (int(math.ceil(steps_to_change)) if 0 <= change.time and steps_to_change < n_steps
                   else n_steps)
    p_believed = perturbed_parameters(robot.p_nominal, scenario.model_error)

    def definite(p):
        return np.all(np.linalg.eigvalsh(robot.H(references.q_des[0], p)) > 0)

    if not definite(p_believed):
        raise ConfigError("model_error.relative", relative,
                          "gives an inertia matrix that is not positive definite")
    if not definite(p_after):  # name the factor at fault: the one that fails on its own
        odd_only = changed_parameters(p_before, dataclasses.replace(change, even_factor=1.0))
        name = "even_factor" if definite(odd_only) else "odd_factor"
        raise ConfigError(f"plant.parameter_change.{name}", getattr(change, name),
                          "gives an inertia matrix that is not positive definite")
    path = references.q_des[:: max(1, len(t) // 50)]  # ~50 poses along the path suffice
    lam_max = float(np.max(np.abs(references.lam_des)))
    if scenario.plant.engine == "builtin":  # the RK4 plant's resolution (MuJoCo: its own)
        _reuse(shared, ("plant checks", path_key, scenario.plant), lambda: _check_contact_resolution(
            scenario, robot, surface, path, p_before, lam_max) or True)
    prep = Prepared(scenario, robot, surface, t, references, p_schedule, change_step,
                    p_believed)
    loop_arguments(prep, keep=False)  # builds (and so validates) the observer and controller
    return prep


def _parameter_schedule(robot, change) -> np.ndarray:
    """The plant's p before and after the scenario's parameter change, shape (2, n_p)."""
    p_before = robot.p_nominal.copy()
    p_after = changed_parameters(p_before, change) if change.time >= 0 else p_before.copy()
    return np.stack([p_before, p_after])


def _reuse(shared, key, compute):
    """compute(), or what it gave for `key` before in `shared` (a dict, or None: no reuse)."""
    if shared is None:
        return compute()
    try:
        return shared[key]
    except KeyError:
        value = shared[key] = compute()
        return value
    except TypeError:  # an unhashable field (a list from hand-made config): no reuse
        return compute()


def _observer_model_schedule(prep: Prepared) -> np.ndarray:
    """The observer's own copy of its model parameters before/after the change.

    "true": the scenario's declared plant schedule (a modelling assumption, labelled as
    such, that reproduces Fig. 4(c)); "nominal" and "adaptive" (whose p_hat the loop reads
    from the controller): the believed starting model.
    """
    if prep.scenario.observer.model == "true":
        return prep.p_schedule.copy()
    return np.stack([prep.p_believed, prep.p_believed])


def initial_configuration(prep: Prepared) -> np.ndarray:
    """q(0): on the desired pose (spec §5), at rest and in contact. On the compliant surface
    "in contact" means pressed in by the static deflection lam_des(0) / k_e along the
    normal, so that the run starts at the desired force rather than unloaded."""
    q0 = prep.references.q_des[0].copy()
    contact = prep.scenario.plant.contact
    if contact.model != "compliant":
        return q0
    depth = max(float(prep.references.lam_des[0]), 0.0) / contact.stiffness
    if not depth <= MAX_DEFLECTION:
        raise ConfigError("plant.contact.stiffness", contact.stiffness,
                          f"too soft: the surface starts pressed in by lam_des(0) / k = {depth:.3g} m "
                          f"(allowed: at most {MAX_DEFLECTION:g} m)")
    x, y, phi_tool = prep.references.x_des[0]
    normal = prep.surface.J_phi_x
    return prep.robot.ik(x - depth * normal[0], y - depth * normal[1], phi_tool,
                         elbow=prep.scenario.trajectory.elbow)


def loop_arguments(prep: Prepared, keep=True, windows=SPEC_WINDOWS):
    """The tuples `closed_loop` takes, with fresh state and log arrays."""
    sc = prep.scenario
    robot = prep.robot
    n, n_p = robot.n, len(robot.p_nominal)
    n_steps = len(prep.t) if keep else 1
    refs = prep.references
    contact = sc.plant.contact
    q0 = initial_configuration(prep)
    params = plant_params(n, contact=contact.model, baumgarte=float(sc.plant.baumgarte),
                          stiffness=contact.stiffness, damping=contact.damping,
                          friction_coefficient=contact.friction_coefficient,
                          viscous_friction=contact.viscous_friction,
                          friction_velocity=contact.friction_velocity,
                          joint_coulomb=sc.plant.joint_coulomb,
                          joint_friction_speed=sc.plant.joint_friction_speed)
    plant = (q0, np.zeros(n), prep.p_schedule, prep.change_step, prep.surface.kernel_params(),
             params, sc.actuation.build(n), float(sc.control_period), sc.plant.substeps,
             float(sc.plant.max_joint_speed), float(sc.plant.max_force))
    sensing = sc.sensing.build(n, q0)
    if sc.observer.kind == ORACLE_NAME:
        obs_code, obs_params, obs_state = observers.ORACLE, np.zeros(1), np.zeros(1)
    else:
        kind = observers.REGISTRY[sc.observer.kind]
        obs_code = kind.code
        obs_params, obs_state = kind.build(sc.observer, robot, sc.control_period, q0)
    obs_model = ADAPTIVE if sc.observer.model == "adaptive" else 0
    observer = (obs_code, obs_params, obs_state, obs_model, _observer_model_schedule(prep))
    ctrl = controllers.REGISTRY[sc.controller.kind]
    ctrl_params, ctrl_state = ctrl.build(sc.controller, robot, prep.p_believed.copy())
    controller = (ctrl.code, ctrl_params, ctrl_state)
    references = (refs.q_des, refs.qd_des, refs.qdd_des, refs.lam_des, refs.x_des)
    logs = (keep, np.zeros((n_steps, n)), np.zeros((n_steps, n)), np.zeros((n_steps, n)),
            np.zeros((n_steps, n)), np.zeros(n_steps), np.zeros(n_steps),
            np.zeros((n_steps, n_p)), np.zeros(n_steps), np.zeros((n_steps, n)),
            np.zeros(n_steps, dtype=np.int64))
    # half-open windows; one reaching the end of the run includes its last sample
    end = prep.t[-1]
    windows = np.array([(a, np.inf if b >= end else b) for a, b in windows] + [(0.0, np.inf)])
    stats = (windows, empty_stats(windows))
    return plant, sensing, observer, controller, references, logs, stats


def provenance() -> dict:
    """Package version, git revision, library versions, platform and the run's UTC time
    (`sensorless.provenance`); the command line adds its invocation when it saves."""
    from . import provenance as _provenance

    return {**_provenance.environment(), "utc_time": _provenance.utc_now()}


DIVERGENCE = {
    NON_FINITE: "a non-finite value",
    JOINT_SPEED: "a joint speed beyond plant.max_joint_speed",
    CONTACT_FORCE: "a contact force beyond plant.max_force",
}


def divergence_message(status, joint, t, q, qd, lam) -> str:
    """One line: when the run diverged, which quantity, its value, and the state."""
    which = {NON_FINITE: "non-finite state, torque or estimate" + (f" (joint {joint + 1})" if joint >= 0 else ""),
             JOINT_SPEED: f"qd{joint + 1} = {qd[joint]:.4g} rad/s" if joint >= 0 else "",
             CONTACT_FORCE: f"lam = {lam:.4g} N"}[status]
    return (f"diverged at t = {t:.4f} s: {which} ({DIVERGENCE[status]}); "
            f"q = {np.round(q, 4).tolist()} rad, qd = {np.round(qd, 4).tolist()} rad/s")


def simulate(scenario: Scenario) -> Result:
    """Run one scenario in the compiled closed loop and return its Result.

    A run that diverges stops at once; the Result then holds what was computed up to that
    instant, with complete=False and a status naming the time, quantity and value.
    """
    prep = prepare(scenario)
    if scenario.plant.engine == "mujoco":  # loaded only when asked for
        from .mujoco_plant import simulate_mujoco

        return simulate_mujoco(prep)[0]
    args = loop_arguments(prep)
    n_done, status, joint = closed_loop(*args)
    return _pack(prep, args[5], args[6], n_done, status, joint)


def _pack(prep, logs, stats, n_done, status, joint) -> Result:
    (_, log_q, log_qd, log_qd_hat, log_tau, log_lam, log_lam_hat, log_p_hat, log_phi,
     log_tau_applied, log_saturated) = (a[:n_done] if isinstance(a, np.ndarray) else a for a in logs)
    t = prep.t[:n_done]
    refs = prep.references
    pose = np.zeros((n_done, 3))
    poses(log_q, pose)
    complete = status == OK
    message = "complete"
    if not complete:
        k = n_done - 1
        message = divergence_message(status, joint, t[k], log_q[k], log_qd[k], log_lam[k])
    return Result(
        t=t, q=log_q, qd=log_qd, qd_hat=log_qd_hat, tau=log_tau, lam=log_lam,
        lam_hat=log_lam_hat, lam_des=refs.lam_des[:n_done], p_hat=log_p_hat, phi=log_phi,
        x=pose[:, 0], y=pose[:, 1], phi_tool=pose[:, 2],
        x_des=refs.x_des[:n_done, 0], y_des=refs.x_des[:n_done, 1],
        phi_tool_des=refs.x_des[:n_done, 2], q_des=refs.q_des[:n_done],
        tau_applied=log_tau_applied, saturated=log_saturated,
        scenario=prep.scenario, provenance=provenance(), complete=complete, status=message,
        streamed=stats[1].copy())
