"""`simulate(scenario) -> Result`: resolve a scenario and run the compiled closed loop.

The loop itself is `loop.closed_loop` (its docstring states the order sample -> observe ->
control -> hold); this module turns the scenario's dataclasses into the loop's arrays,
validates what needs physics to validate, and packs the logs into a `Result`.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from . import controllers, gains, observers
from .config import Scenario
from .errors import ConfigError, IncompatibleError, nonnegative_per_joint
from .loop import (ADAPTIVE, CONTACT_FORCE, FOLLOW_SCHEDULE, JOINT_SPEED, NON_FINITE, OK,
                   REFERENCE,
                   LoopArguments, Logs, ObserverModel, Plant, References, Sensing, Stats,
                   Gathered, check_scratch, closed_loop, empty_stats, new_logs, new_scratch)
from .metrics import SPEC_WINDOWS
from .plant import plant_params, work_size as plant_work_size
from .results import Result
from .robots import get_robot
from .robots.interface import task_sizes
from .surfaces import InclinedLine
from .trajectories import build_references, poses

OBSERVER_MODELS = observers.MODELS
ENGINES = ("builtin", "mujoco")  # "mujoco": the plant in MuJoCo, module mujoco_plant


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
    # the controller's model of the surface where the plant's (`surface`) differs from it
    # (surface.offset_error / tilt_error_deg); None: the same
    model_surface: object = None


def plant_drive_settings(plant, n) -> dict:
    """The `plant_params` keywords of the joint friction and the unmodelled drives: the
    unmodelled Coulomb friction is added to plant.joint_coulomb (one friction model, the
    plant's tanh of joint_friction_speed); all zero without `plant.unmodelled`, so that a
    plant without them has the parameter values it always had."""
    armature, damping, coulomb = plant.unmodelled.per_joint(n)
    joint = nonnegative_per_joint("plant.joint_coulomb", plant.joint_coulomb, n, "N m")
    return dict(joint_coulomb=joint + coulomb, joint_friction_speed=plant.joint_friction_speed,
                armature=armature, drive_damping=damping)


def plant_parameters(robot, p_schedule, drives):
    """(the plant's parameter schedule, its drive settings): a robot that declares Coulomb
    friction in its model (f tanh(qd / v_s), robots.urdf "drives") has it in the plant as
    the plant's own stiffer joint friction (plant.joint_coulomb's model, added there), not
    the controller's smooth one; otherwise both unchanged (the same arrays)."""
    slices = robot.drive_slices() if hasattr(robot, "drive_slices") else {}
    if "coulomb" not in slices:
        return p_schedule, drives
    cut = slices["coulomb"]
    if np.any(p_schedule[:, cut] != p_schedule[0, cut]):
        raise ConfigError("plant.parameter_change", "a change of the Coulomb friction",
                          "the plant's joint friction cannot change during a run")
    p_plant = p_schedule.copy()
    p_plant[:, cut] = 0.0
    # read-only like the schedule it replaces (prepare's cached arrays are): the array's
    # flag is part of numba's type, so a writable copy compiled the whole loop again
    p_plant.flags.writeable = p_schedule.flags.writeable
    return p_plant, dict(drives, joint_coulomb=drives["joint_coulomb"] + p_schedule[0, cut])


def _check_per_joint(scenario, robot):
    """The per-joint settings have one entry per joint of this robot."""
    coulomb = nonnegative_per_joint("plant.joint_coulomb", scenario.plant.joint_coulomb,
                                    robot.n, "N m")
    if np.any(coulomb > MAX_TORQUE):
        raise ConfigError("plant.joint_coulomb", list(scenario.plant.joint_coulomb),
                          f"allowed: {robot.n} numbers from 0 to {MAX_TORQUE:g} N m")
    scenario.plant.unmodelled.per_joint(robot.n)  # one per joint, or one for all


# Largest (rate x plant step) the explicit RK4 plant is allowed: oscillatory modes need
# accuracy (about 12 steps per period of oscillation), purely dissipative ones only
# stability (RK4's real-axis limit is 2.785; 2 leaves a margin).
MAX_OSCILLATORY_STEP = 0.5
MAX_DISSIPATIVE_STEP = 2.0
# Bounds on numbers with no physical limit of their own (checked by the config classes,
# `config`), far beyond any arm but small enough that squares, products and step counts stay
# finite.
from .config import MAX_FORCE, MAX_LENGTH, MAX_SAMPLES, MAX_TORQUE, MIN_SPEED, MIN_TIME  # noqa: E402,F401
MAX_DEFLECTION = 0.1  # m: how far a compliant surface may start pressed in, lam_des(0) / k


def _spatial_tangent_mass(robot, surface, q_path, H_inv):
    """The lightest effective mass of the tool point along a 3-D surface's tangent plane
    on the path: 1 / the largest eigenvalue of T J_v H^-1 J_v^T T (T = 1 - n n^T)."""
    lightest = math.inf
    for q, Hi in zip(q_path, H_inv):
        J_v = robot.jacobian(q)[0:3]
        normal = surface.gradient(robot.tool_pose(q)[0:3])
        T = np.eye(3) - np.outer(normal, normal)
        mobility = float(np.linalg.eigvalsh(T @ J_v @ Hi @ J_v.T @ T)[-1])
        lightest = min(lightest, 1.0 / mobility) if mobility > 0 else lightest
    return lightest


def _stiff_rates(scenario, robot, surface, q_path, p, lam_max):
    """The plant's fastest linearised modes: (rate 1/s, oscillatory?, field, what) tuples.

    Evaluated at the lightest effective masses along the reference path q_path.
    """
    plant, contact = scenario.plant, scenario.plant.contact
    armature, drive_damping, unmodelled_coulomb = plant.unmodelled.per_joint(robot.n)
    H_inv = np.linalg.inv(np.array([robot.H(q, p) + np.diag(armature)
                                    for q in q_path]))  # (poses, n, n)
    if getattr(surface, "constraints", 1) > 1:  # m rows: the lightest normal direction
        J_phi = np.array([surface.J_phi(robot, q) for q in q_path])  # (poses, m, n)
        A = np.einsum("kri,kij,ksj->krs", J_phi, H_inv, J_phi)
        J_phi = None
        normal_mass = float(np.min(1.0 / np.linalg.eigvalsh(A)[:, -1]))
        tangent_mass = math.inf
    elif getattr(surface, "spatial", False):
        J_phi = np.array([surface.J_phi(robot, q) for q in q_path])
        tangent_mass = _spatial_tangent_mass(robot, surface, q_path, H_inv)
    else:
        J = np.array([robot.jacobian(q) for q in q_path])  # (poses, 3, n)
        J_phi = surface.J_phi_x @ J
        J_t = np.append(surface.tangent, 0.0) @ J
        tangent_mass = float(np.min(1.0 / np.einsum("ki,kij,kj->k", J_t, H_inv, J_t)))
    if J_phi is not None:
        normal_mass = float(np.min(1.0 / np.einsum("ki,kij,kj->k", J_phi, H_inv, J_phi)))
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
    declared = (robot.drive_values(p)[2] if hasattr(robot, "drive_values")
                else np.zeros(robot.n))  # the model's Coulomb friction: in the plant's model
    coulomb = ((nonnegative_per_joint("plant.joint_coulomb", plant.joint_coulomb, robot.n, "N m")
                + unmodelled_coulomb + declared) / plant.joint_friction_speed)
    if np.any(drive_damping > 0):
        j = int(np.argmax(drive_damping / joint_inertia))
        rates.append((float(drive_damping[j] / joint_inertia[j]), False,
                      "plant.unmodelled.damping",
                      f"the joint {j + 1} unmodelled damping ({drive_damping[j]:.3g} N m s/rad "
                      f"on {joint_inertia[j]:.3g} kg m^2)"))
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


def _check_dimensions(scenario, robot, surface):
    """A 3-D surface needs a robot that moves in space and a planar one a planar robot."""
    spatial_robot = bool(getattr(robot, "spatial", False))
    if bool(getattr(surface, "spatial", False)) != spatial_robot:
        robot_kind = getattr(scenario.robot, "kind", scenario.robot)
        allowed = ("a 3-D surface kind (plane, sphere, cylinder)" if spatial_robot
                   else "a planar surface kind (inclined-line)")
        raise IncompatibleError("surface.kind", scenario.surface.kind,
                                f"robot '{robot_kind}' is {'spatial' if spatial_robot else 'planar'}; "
                                f"allowed: {allowed}")
    contact = scenario.plant.contact
    if spatial_robot and scenario.task is None:
        raise ConfigError("task", None, "missing: a spatial robot needs a [task] table (kinds: "
                                        "plane-segment, plane-circle, sphere-arc, cylinder-helix)")
    if not spatial_robot and scenario.task is not None:
        raise IncompatibleError("task.kind", scenario.task.kind,
                                "a [task] is for spatial robots; a planar robot follows [trajectory]")
    if contact.model == "rigid" and contact.start_gap != 0.0:
        raise IncompatibleError("plant.contact.start_gap", contact.start_gap,
                                "allowed: 0 with the rigid (bilateral) contact; a start off "
                                "the surface needs plant.contact.model = 'compliant'")
    if not spatial_robot and contact.start_gap != 0.0:
        raise IncompatibleError("plant.contact.start_gap", contact.start_gap,
                                "allowed: 0 on a planar arm (a start off the surface is for "
                                "arms in 3-D)")
    if spatial_robot and contact.model == "rigid":
        # the rigid constraint's surface friction acts along a planar tangent only (the
        # compliant contact's is in the tangent plane, MuJoCo's its own friction cone)
        mujoco = scenario.plant.engine == "mujoco"
        for name in ("viscous_friction",) if mujoco else ("friction_coefficient", "viscous_friction"):
            if getattr(contact, name) != 0.0:
                raise IncompatibleError(f"plant.contact.{name}", getattr(contact, name),
                                        "allowed: 0 on a 3-D surface (surface friction is "
                                        "modelled for planar arms only)")


def constraint_count(surface) -> int:
    """m, the surface's number of constraints (1 but for kinds like the groove)."""
    return int(getattr(surface, "constraints", 1))


def _check_constraints(scenario, surface):
    """m > 1 constraints run only with the kinds whose kernels are written for m rows (a
    kind's own class declares CONSTRAINTS), eq. (25)'s recovery, the builtin plant; and
    `force.scale` has one number per constraint."""
    m = constraint_count(surface)
    scale = scenario.force.scale
    if scale is not None and len(scale) != m:
        raise ConfigError("force.scale", list(scale),
                          f"expected {m} number(s), one per constraint of surface "
                          f"'{scenario.surface.kind}'")
    if m == 1:
        return
    what = f"surface '{scenario.surface.kind}' has m = {m} constraints"
    for section, config, registry in (("observer", scenario.observer, observers.REGISTRY),
                                      ("controller", scenario.controller, controllers.REGISTRY)):
        if vars(type(config)).get("CONSTRAINTS", 1) < m:
            able = [name for name, cls in registry.items() if vars(cls).get("CONSTRAINTS", 1) >= m]
            raise IncompatibleError(f"{section}.kind", config.kind,
                                    f"{what}; allowed: {', '.join(map(repr, able))}")
    obs = scenario.observer
    if getattr(obs, "force_recovery", "eq25") != "eq25":
        raise IncompatibleError("observer.force_recovery", obs.force_recovery,
                                f"{what}; allowed: 'eq25' (eq. 25 for m constraints)")
    if scenario.plant.engine != "builtin":
        raise IncompatibleError("plant.engine", scenario.plant.engine,
                                f"{what}; allowed: 'builtin' (the MuJoCo plant has one contact)")


def _check_gpi_speed(scenario):
    """|1 + T p| < 1 (forward Euler, see observers.gpi) needs |p| T < 2 for every pole p:
    refuse faster poles before designing with them (their polynomial would overflow)."""
    obs, T = scenario.observer, scenario.control_period
    if obs.kind != "gpi" or obs.gains is not None or (obs.poles is None and obs.omega0 is None):
        return  # an omitted omega0 is designed within the bound (gains.py)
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
    it, as batch runs do; its arrays are read by the loop, never written (read-only).
    None: the process keeps the last few paths (`_PROCESS_CACHE`).
    """
    return prepare_with_arguments(scenario, shared=shared)[0]


def prepare_with_arguments(scenario: Scenario, *, shared: dict | None = None,
                           keep: bool = False, with_state: bool = False,
                           zeroed: bool = True) -> tuple:
    """`prepare`, and the `loop_arguments(prep, keep)` it builds to validate the observer
    and controller: fresh, unused, so its caller need not build them again (simulate with
    the logs, keep=True; a batch with keep="metrics" without them). with_state: (prep,
    args, their `loop.Gathered` state); zeroed: as `loop_arguments`."""
    if not isinstance(scenario, Scenario):
        raise ConfigError("scenario", type(scenario).__name__, "expected a sensorless.Scenario")
    # the fields are checked by the config classes themselves (config, validate); here
    # what needs the robot, physics, or several sections at once
    robot = _reuse(shared, ("robot", scenario.robot), lambda: get_robot(scenario.robot))
    _check_per_joint(scenario, robot)
    traj = scenario.trajectory
    traj.check_timing(scenario.control_period)
    obs, ctrl = scenario.observer, scenario.controller
    _check_gpi_speed(scenario)
    if obs.model == "adaptive" and not ctrl.ADAPTS:
        raise IncompatibleError("observer.model", obs.model,
                                f"'adaptive' needs an adaptive controller; '{ctrl.kind}' does not adapt")
    relative = scenario.model_error.relative

    n_steps = int(round(scenario.duration / scenario.control_period)) + 1
    surface = _reuse(shared, ("surface", scenario.surface), scenario.surface.build)
    _check_dimensions(scenario, robot, surface)
    real_surface = _real_surface(scenario)
    _check_constraints(scenario, surface)
    path_key = (scenario.robot, n_steps, scenario.control_period, scenario.surface, traj,
                scenario.force, scenario.task)
    if scenario.task is not None:  # a spatial robot: its task by posture-optimal IK
        from .tasks_spatial import task_references
        references = _reuse(shared, ("references", path_key), lambda: task_references(
            robot, surface, scenario.task, scenario.force,
            np.arange(n_steps) * scenario.control_period))
    else:
        references = _reuse(shared, ("references", path_key), lambda: build_references(
            robot, surface, traj, scenario.force, np.arange(n_steps) * scenario.control_period,
            elbow=traj.elbow))
    t = references.t

    change = scenario.plant.parameter_change
    p_schedule = _reuse(shared, ("parameter schedule", scenario.robot, change),
                        lambda: _parameter_schedule(robot, change))
    p_before, p_after = p_schedule
    change_step = (min(n_steps, int(math.ceil(change.time / scenario.control_period - 1e-9)))
                   if change.happens else n_steps)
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
    # omitted gains designed from the model at the start pose and the period (gains.py);
    # the prepared scenario states every gain the loop runs with
    scenario = gains.resolve(scenario, robot, references, p_believed, designed=lambda: _reuse(
        shared, ("designed gains", path_key, scenario.model_error), lambda: gains.design(
            robot, references, p_believed, scenario.control_period, gains.motion_time(scenario))))
    path = references.q_des[:: max(1, len(t) // 50)]  # ~50 poses along the path suffice
    lam_max = float(np.max(np.abs(references.lam_des)))
    if scenario.plant.engine == "builtin":  # the RK4 plant's resolution (MuJoCo: its own)
        _reuse(shared, ("plant checks", path_key, scenario.plant), lambda: _check_contact_resolution(
            scenario, robot, surface, path, p_before, lam_max) or True)
    prep = Prepared(scenario, robot, surface if real_surface is None else real_surface, t,
                    references, p_schedule, change_step, p_believed,
                    None if real_surface is None else surface)
    # builds (and so validates) the observer and controller
    built = loop_arguments(prep, keep=keep, with_state=with_state, zeroed=zeroed)
    return (prep, *built) if with_state else (prep, built)


def _real_surface(scenario):
    """The plant's surface where the scenario says it differs from the model
    (`real_surface()` of the surface kind), else None. Only a controller that keeps its own
    model of the surface (OWN_SURFACE_MODEL) may run on it: the loop hands its surface to
    the observer and the controller, which would read the real one's geometry."""
    real = getattr(scenario.surface, "real_surface", lambda: None)()
    if real is not None and not getattr(scenario.controller, "OWN_SURFACE_MODEL", False):
        field = ("surface.offset_error" if getattr(scenario.surface, "offset_error", 0.0)
                 else "surface.tilt_error_deg")
        raise IncompatibleError(field, getattr(scenario.surface, field.split(".")[1]),
                                f"controller '{scenario.controller.kind}' uses the loop's "
                                "surface as its model; allowed with 'phased-hybrid', which "
                                "keeps its own (or 0)")
    return real


def _parameter_schedule(robot, change) -> np.ndarray:
    """The plant's p before and after the scenario's parameter change, shape (2, n_p)."""
    p_before = robot.p_nominal.copy()
    p_after = changed_parameters(p_before, change) if change.happens else p_before.copy()
    return np.stack([p_before, p_after])


# What prepare computes from a scenario's frozen, hashable parts alone (robot, surface,
# references by inverse kinematics, parameter schedule, plant checks) is kept for the
# process, for the last few paths: a second simulate() of the same path skips them
# (issue 11: simulate() end to end near the loop alone). Arrays in it are read-only.
_PROCESS_CACHE: OrderedDict = OrderedDict()
_PROCESS_CACHE_SIZE = 64


def _read_only(value):
    for array in (value if isinstance(value, tuple) else
                  getattr(value, "__dict__", {}).values() if hasattr(value, "q_des") else
                  (value,)):
        if isinstance(array, np.ndarray):
            array.flags.writeable = False
    return value


def _remember(key, value):
    """Keep `value` for `key` in the process's cache, dropping the oldest beyond its size."""
    _PROCESS_CACHE[key] = value
    _PROCESS_CACHE.move_to_end(key)
    while len(_PROCESS_CACHE) > _PROCESS_CACHE_SIZE:
        _PROCESS_CACHE.popitem(last=False)


class SharedWithProcess(dict):
    """A `shared` dict for `prepare` that also reads and feeds the process's cache of recent
    paths: what a batch's members share is kept for the next batch (or simulate()) on the
    same path, e.g. variants that differ only in their parameters skip the inverse
    kinematics of their references (`batch.simulate_batch`)."""

    def __missing__(self, key):
        value = _PROCESS_CACHE[key]  # KeyError: not known; _reuse computes it
        _PROCESS_CACHE.move_to_end(key)
        dict.__setitem__(self, key, value)
        return value

    def __setitem__(self, key, value):
        dict.__setitem__(self, key, value)
        _remember(key, value)


def _reuse(shared, key, compute):
    """compute(), or what it gave for `key` before: in `shared` (a dict), or, if None, in
    the process's small cache of recent paths."""
    cache = _PROCESS_CACHE if shared is None else shared
    try:
        value = cache[key]
        if shared is None:
            cache.move_to_end(key)
        return value
    except KeyError:
        value = _read_only(compute())
        if shared is None:
            _remember(key, value)
        else:
            shared[key] = value
        return value
    except TypeError:  # an unhashable field (a list from hand-made config): no reuse,
        # but read-only all the same: the flag is part of the loop's numba type, and a
        # writable array compiled the whole loop a second time
        return _read_only(compute())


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
    normal, so that the run starts at the desired force rather than unloaded. A controller
    with its own start (`initial_configuration(prep)`, e.g. phased-hybrid above the
    surface) gives q(0) itself."""
    start = getattr(prep.scenario.controller, "initial_configuration", None)
    if start is not None:
        return start(prep)
    q0 = prep.references.q_des[0].copy()
    contact = prep.scenario.plant.contact
    if contact.model != "compliant":
        return q0
    if getattr(prep.robot, "spatial", False):
        return spatial_start(prep)
    depth = max(float(prep.references.lam_des[0]), 0.0) / contact.stiffness
    if not depth <= MAX_DEFLECTION:
        raise ConfigError("plant.contact.stiffness", contact.stiffness,
                          f"too soft: the surface starts pressed in by lam_des(0) / k = {depth:.3g} m "
                          f"(allowed: at most {MAX_DEFLECTION:g} m)")
    x, y, phi_tool = prep.references.x_des[0]
    normal = prep.surface.J_phi_x
    return prep.robot.ik(x - depth * normal[0], y - depth * normal[1], phi_tool,
                         elbow=prep.scenario.trajectory.elbow)


def spatial_start(prep: Prepared) -> np.ndarray:
    """q(0) of an arm in 3-D on the compliant surface: the desired pose moved along the
    normal(s) so that every constraint's gap is plant.contact.start_gap (the tool at rest
    off the surface, lam = 0) or, with no gap, minus the static deflection lam_des,r(0) / k
    (pressed in at the desired force); the orientation kept. The tool point moves by the
    least-squares solution of N dp = gap (N the normals' rows), exact for independent
    normals, and the pose is solved by the task's inverse kinematics."""
    from .tasks_spatial import solve_spatial_path

    contact = prep.scenario.plant.contact
    robot, surface = prep.robot, prep.surface
    m = constraint_count(surface)
    lam0 = np.maximum(np.ravel(prep.references.lam_des[0]) * np.ones(m), 0.0)
    if contact.start_gap > 0.0:
        gap = np.full(m, float(contact.start_gap))
    else:
        gap = -lam0 / contact.stiffness
        if not np.all(-gap <= MAX_DEFLECTION):
            raise ConfigError("plant.contact.stiffness", contact.stiffness,
                              f"too soft: the surface starts pressed in by lam_des(0) / k = "
                              f"{float(np.max(-gap)):.3g} m (allowed: at most {MAX_DEFLECTION:g} m)")
    x = prep.references.x_des[0]
    q_des0 = prep.references.q_des[0]
    normals = (surface.normals if m > 1 else  # a groove: its planes' normals
               np.atleast_2d(surface.gradient(x[0:3])))
    p_start = x[0:3] + np.linalg.lstsq(normals, gap, rcond=None)[0]
    q0 = np.empty((1, robot.n))
    status, _ = solve_spatial_path(robot.bundle(), p_start[None, :].copy(),
                                   np.ascontiguousarray(x[3:12][None, :]), q_des0.copy(),
                                   q_des0.copy(), np.ones(robot.n), 1e-6, q0, np.empty(1))
    if status != 0:
        raise ConfigError("plant.contact.start_gap", contact.start_gap,
                          "the start pose off the surface is out of the arm's reach (no "
                          "inverse kinematics solution converged)")
    return q0[0]


def loop_arguments(prep: Prepared, keep=True, windows=SPEC_WINDOWS, *,
                   with_state: bool = False, zeroed: bool = True) -> LoopArguments:
    """The named groups `closed_loop` takes, with fresh state and log arrays.

    with_state: (the arguments, their `loop.Gathered` state), from which `simulate` makes
    fresh arguments for another run of the same scenario without the builders.
    zeroed=False: logs for `closed_loop` alone, not zeroed if their block is reused
    (`loop.new_logs`)."""
    sc = prep.scenario
    robot = prep.robot
    n, n_p = robot.n, len(robot.p_nominal)
    contact = sc.plant.contact
    q0 = initial_configuration(prep)
    p_plant, drives = plant_parameters(robot, prep.p_schedule, plant_drive_settings(sc.plant, n))
    params = plant_params(n, contact=contact.model, baumgarte=float(sc.plant.baumgarte),
                          stiffness=contact.stiffness, damping=contact.damping,
                          friction_coefficient=contact.friction_coefficient,
                          viscous_friction=contact.viscous_friction,
                          friction_velocity=contact.friction_velocity, **drives)
    plant = Plant(q=q0, qd=np.zeros(n), p_schedule=p_plant, change_step=prep.change_step,
                  params=params,
                  actuation=sc.actuation.build(n, getattr(robot, "torque_limits", lambda: None)()),
                  control_period=float(sc.control_period), substeps=sc.plant.substeps,
                  max_joint_speed=float(sc.plant.max_joint_speed),
                  max_force=float(sc.plant.max_force),
                  work=np.zeros(plant_work_size(n, *task_sizes(robot))))
    sensing = Sensing(*sc.sensing.build(n, q0))
    m = constraint_count(prep.surface)
    observer = sc.observer.bundle(robot, sc.control_period, q0, prep.p_believed, m)
    model = ObserverModel(ADAPTIVE if sc.observer.model == "adaptive" else FOLLOW_SCHEDULE,
                          _observer_model_schedule(prep), np.zeros(n_p))
    build_for = getattr(sc.controller, "build_for", None)  # a kind built from prep itself
    controller = (build_for(prep) if build_for is not None else
                  sc.controller.build(robot, prep.p_believed.copy(),
                                      **({"constraints": m} if m > 1 else {})))
    logs = _new_logs(prep, keep, zeroed)
    # half-open windows; one reaching the end of the run includes its last sample
    end = prep.t[-1]
    windows = np.array([(a, np.inf if b >= end else b) for a, b in windows] + [(0.0, np.inf)])
    stats = Stats(windows, empty_stats(windows))
    # the per-run arrays the loop reads and writes at every step, in one block (`Gathered`)
    state = Gathered((plant, sensing, observer, model, controller, stats,
                      new_scratch(n, task_sizes(robot)[1]),
                      *safety_bundles(prep, q0, prep.p_believed, p_plant[0])))
    args = _assembled(prep, state.groups, logs)
    check_scratch(args, n_p, {"observer": sc.observer.kind, "controller": sc.controller.kind,
                              "robot": getattr(sc.robot, "KIND", sc.robot)},
                  *task_sizes(robot))
    if with_state:
        return args, state
    return args


def safety_bundles(prep: Prepared, q0, p_model, p_plant) -> tuple:
    """(supervisor, faults, brakes): their bundles for prep, each None when off
    (`supervisor`, `faults`, `brakes`; p_plant: the plant's parameters at t = 0)."""
    from . import brakes, faults, supervisor

    return (supervisor.build(prep.scenario.supervisor, prep, q0, p_model),
            faults.build(prep.scenario.faults, prep), brakes.build(prep, q0, p_plant))


def provenance() -> dict:
    """Package version, git revision, library versions, platform and the run's UTC time
    (`sensorless.provenance`); the command line adds its invocation when it saves."""
    from . import provenance as _provenance

    return {**_provenance.environment(), "utc_time": _provenance.utc_now()}


DIVERGENCE = {
    NON_FINITE: "a non-finite value",
    JOINT_SPEED: "a joint speed beyond plant.max_joint_speed",
    CONTACT_FORCE: "a contact force beyond plant.max_force",
    REFERENCE: "a reference its source could not produce",
}


def divergence_message(status, joint, t, q, qd, lam) -> str:
    """One line: when the run diverged, which quantity, its value, and the state."""
    which = {NON_FINITE: "non-finite state, torque or estimate" + (f" (joint {joint + 1})" if joint >= 0 else ""),
             JOINT_SPEED: f"qd{joint + 1} = {qd[joint]:.4g} rad/s" if joint >= 0 else "",
             CONTACT_FORCE: "lam = " + ", ".join(f"{v:.4g}" for v in np.ravel(lam)) + " N",
             REFERENCE: f"reference source status {joint}"}[status]
    return (f"diverged at t = {t:.4f} s: {which} ({DIVERGENCE[status]}); "
            f"q = {np.round(q, 4).tolist()} rad, qd = {np.round(qd, 4).tolist()} rad/s")


def simulate(scenario: Scenario, *, check: bool = True) -> Result:
    """Run one scenario in the compiled closed loop and return its Result.

    The loop samples the joint angles, runs the observer (eqs. 15-17, 21, 25 for the GPI
    observer) and the controller (eqs. 28-32 for the adaptive hybrid one), and holds the
    torque over the control period while the plant integrates (RK4). A run that diverges
    stops at once; the Result then holds what was computed up to that instant, with
    ``complete=False`` and a status naming the time, quantity and value.

    Parameters
    ----------
    scenario : Scenario
        The resolved scenario, e.g. ``scenarios.load("paper-fig4")``.
    check : bool, optional
        First run the stability check (`stability.check`: the loop linearised along the
        reference path) and refuse a loop it finds unstable (default True); False runs
        it anyway. The verdict is kept for the scenario, so repeated runs check once.

    Returns
    -------
    Result
        The run: arrays of K = duration / control_period + 1 samples, time first.

    Raises
    ------
    ConfigError
        The scenario is refused before anything runs (one line: field, value, what is
        allowed), e.g. a pose out of reach or an observer too fast for the control period.
    UnstableError
        The stability check finds a growing mode (one line naming the mode's joints and
        its growth rate, 1/s); nothing has run.
    """
    if check:
        from .stability import require_stable

        require_stable(scenario)
    if isinstance(scenario, Scenario) and scenario.plant.engine == "mujoco":  # loaded only when asked for
        from .mujoco_plant import simulate_mujoco

        return simulate_mujoco(prepare(scenario))[0]
    prep, args = _run_arguments(scenario)
    n_done, status, joint = closed_loop(args)
    result = _pack(prep, args.logs, args.stats, n_done, status, joint, pose_logged=True,
                   supervisor=args.supervisor)
    annotate = getattr(scenario.controller, "annotate", None)  # a kind's own logs (phases)
    return result if annotate is None else annotate(result, args.controller, prep.robot)


# The last few scenarios simulate() ran: their Prepared and the loop's state as the builders
# made it (`loop.Gathered`), so that running the same scenario again (a frozen, hashable
# value: the same validation, references and builders' output) copies that state into a
# fresh block instead of validating and building it again (issue 11: simulate() end to end
# near the loop alone). Logs are new for every run.
_RUNS: OrderedDict = OrderedDict()
_RUNS_SIZE = 8
_RUNS_LOCK = threading.Lock()  # simulate() may run in several threads (the loop is nogil)


def _run_arguments(scenario) -> tuple[Prepared, LoopArguments]:
    """(prep, fresh loop arguments with logs) for one run of `scenario` (`_RUNS`)."""
    try:
        with _RUNS_LOCK:
            prep, state = _RUNS[scenario]
            _RUNS.move_to_end(scenario)
    except TypeError:  # an unhashable field (a list from hand-made config): no reuse
        return prepare_with_arguments(scenario, keep=True, zeroed=False)
    except KeyError:
        prep, args, state = prepare_with_arguments(scenario, keep=True, with_state=True,
                                                   zeroed=False)  # for closed_loop alone
        if state.reusable:
            with _RUNS_LOCK:
                _RUNS[scenario] = prep, state
                while len(_RUNS) > _RUNS_SIZE:
                    _RUNS.popitem(last=False)
        return prep, args
    # the loop writes every row it reports: a reused log block need not be zeroed
    return prep, _assembled(prep, state.fresh(), _new_logs(prep, True, zeroed=False))


def _new_logs(prep, keep, zeroed=True) -> Logs:
    """The loop's logs for a run of prep: every control instant if keep, else one row."""
    robot = prep.robot
    return new_logs(keep, len(prep.t) if keep else 1, robot.n, len(robot.p_nominal),
                    constraint_count(prep.surface), task_sizes(robot)[1], zeroed=zeroed)


def _assembled(prep, groups, logs) -> LoopArguments:
    """The loop's arguments from the gathered groups (plant, sensing, observer, observer
    model, controller, stats, scratch), the logs, and prep's bundles and references."""
    plant, sensing, observer, model, controller, stats, scratch, supervisor, faults, brakes = groups
    refs = prep.references
    return LoopArguments(prep.robot.bundle(), prep.surface.bundle(), plant, sensing, observer,
                         model, controller,
                         References(refs.q_des, refs.qd_des, refs.qdd_des, refs.lam_des,
                                    refs.x_des),
                         logs, stats, scratch, supervisor, faults, brakes)


def _pack(prep, logs, stats, n_done, status, joint, pose_logged=False,
          supervisor=None) -> Result:
    """The Result of a run whose first n_done instants are in `logs`. pose_logged: the
    loop wrote logs.pose (`closed_loop`); otherwise (a plant outside the loop, MuJoCo) the
    tool pose is computed here from the logged q (`trajectories.poses`, the same kernel)."""
    (_, log_q, log_qd, log_qd_hat, log_tau, log_lam, log_lam_hat, log_p_hat, log_phi,
     log_tau_applied, log_saturated, pose) = (a[:n_done] if isinstance(a, np.ndarray) else a
                                              for a in logs)
    t = prep.t[:n_done]
    refs = prep.references
    if not pose_logged:
        poses(prep.robot.bundle(), log_q, pose)
    complete = status == OK
    spatial = {}
    x_des = refs.x_des[:n_done]
    if pose.shape[1] == 12:  # p, R row-major (tasks_spatial); orientation error as phi_tool
        from .tasks_spatial import rotation_vector
        R, R_des = pose[:, 3:].reshape(-1, 3, 3), x_des[:, 3:].reshape(-1, 3, 3)
        error = np.linalg.norm(rotation_vector(np.swapaxes(R_des, 1, 2) @ R), axis=1)
        spatial = dict(z=pose[:, 2], z_des=x_des[:, 2], rot=rotation_vector(R),
                       rot_des=rotation_vector(R_des))
        pose = np.column_stack([pose[:, 0], pose[:, 1], error])
        x_des = np.column_stack([x_des[:, 0], x_des[:, 1], np.zeros(n_done)])
    message = "complete"
    if not complete:
        k = n_done - 1
        message = divergence_message(status, joint, t[k], log_q[k], log_qd[k], log_lam[k])
    return Result(
        t=t, q=log_q, qd=log_qd, qd_hat=log_qd_hat, tau=log_tau, lam=log_lam,
        lam_hat=log_lam_hat, lam_des=refs.lam_des[:n_done], p_hat=log_p_hat, phi=log_phi,
        x=pose[:, 0], y=pose[:, 1], phi_tool=pose[:, 2],
        x_des=x_des[:, 0], y_des=x_des[:, 1],
        phi_tool_des=x_des[:, 2], q_des=refs.q_des[:n_done],
        tau_applied=log_tau_applied, saturated=log_saturated,
        scenario=prep.scenario, provenance=provenance(), complete=complete, status=message,
        streamed=stats.values.copy(), **spatial, **_fault_fields(prep, supervisor))


def _fault_fields(prep, supervisor) -> dict:
    """The Result's `fault` (a supervisor.Fault or None) and `supervised` for a run whose
    supervisor bundle is `supervisor` (None: no supervisor)."""
    from .supervisor import fault_of

    if supervisor is None:
        return {}
    return {"supervised": True, "fault": fault_of(supervisor.state, prep.robot.n)}
