"""Online identification of model error and joint friction (`observer.model = "identified"`).

The settings (`[observer.identification]`, `IdentificationConfig`) and the Python-side
analysis of docs/identification.md: the information matrix along a reference path
(identifiability) and the standstill bound of Coulomb friction against the normal force.
The compiled estimator is `observers.identified` (a wrapper of the observer's bundle);
equations (I-n) are those of docs/identification.md, (n) the paper's.

In one paragraph: the contact pushes only along J_phi^T, so the observer's lumped
disturbance torque w = H_m(q) z_hat projected onto the annihilator Q(q) of J_phi^T (eq. 5)
contains no contact force, only model error Y Delta_p and joint friction (I-4). A
regularised exponentially weighted least squares on the filtered projected equation (I-5,
I-6) identifies theta = (Delta_p, f_c); the force is then eq. (25) applied to w + Phi theta
(I-7). Observers never read the plant: theta is built from (y, qd_hat, z_hat, tau).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import validate
from .errors import ConfigError


def _boolean(obj, name):
    value = getattr(obj, name)
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(validate.path(obj, name), value, "expected true or false")
    object.__setattr__(obj, name, bool(value))


# The data time one residual_level (sigma_e) refers to: 5 ms, the update period of the
# first design (update_every 5 at 1 kHz), whose prior and data balance it keeps (I-6).
RESIDUAL_PERIOD = 0.005

# The identification's data (I-2a) / (I-2b), docs/identification.md §3.1.
DISTURBANCE_DATA = ("lag-corrected", "applied")


@dataclass(frozen=True)
class IdentificationConfig:
    """The estimator of `observer.model = "identified"` (docs/identification.md §2):
    filter F = a / (s + a) with a = `filter_rate` (I-5); exponential forgetting over
    `horizon`, a least-squares update every `update_every` periods from `start` (I-6);
    Coulomb columns tanh(qd_hat / `coulomb_speed`) if `coulomb` (I-3); the prior
    R0 = (`residual_level` / sigma)^2 with sigma = `prior_relative` abs(p_i) or
    `prior_coulomb`; `friction_gate` (a joint slower than this does not update its Coulomb
    column); the measured options `surface_friction` (I-11) and `static_weighting` (I-12);
    the fit's data `disturbance_data` (I-2b) or (I-2a); per-joint drive columns (I-14)
    `armature` and `damping` (priors `prior_armature`, `prior_damping`); `hidden_weighting`,
    the correction's component along J_phi^T applied as far as the data determine it
    (I-15)."""

    SECTION = "observer.identification"

    filter_rate: float = field(default=5.0, metadata={"unit": "1/s", "range": "> 0, filter_rate T < 1"})
    horizon: float = field(default=2.0, metadata={"unit": "s", "range": "> update_every T"})
    update_every: int = field(default=10, metadata={"unit": "control periods", "range": "integer 1 to 100000"})
    start: float = field(default=0.3, metadata={"unit": "s", "range": ">= 0"})
    coulomb: bool = field(default=True, metadata={"unit": "—", "range": "true or false"})
    coulomb_speed: float = field(default=0.02, metadata={"unit": "rad/s", "range": "> 0"})
    prior_relative: float = field(default=0.2, metadata={"unit": "— (of abs(p_i))", "range": "> 0"})
    prior_coulomb: float = field(default=3.0, metadata={"unit": "N m", "range": "> 0"})
    residual_level: float = field(default=0.5, metadata={"unit": "N m", "range": "> 0"})
    # 3 coulomb_speed: below it tanh(qd / v_c) < 0.995, the sign of the friction is not
    # defined by the estimated velocity (docs/identification.md §5)
    friction_gate: float = field(default=0.06, metadata={"unit": "rad/s", "range": ">= 0 (0 = off)"})
    # (I-11): one column J_t^T |lam_hat| tanh(v_t / surface_speed) for the surface's
    # Coulomb friction coefficient mu (prior sigma prior_surface); gated below
    # 3 surface_speed when friction_gate > 0
    surface_friction: bool = field(default=False, metadata={"unit": "—", "range": "true or false"})
    surface_speed: float = field(default=0.005, metadata={"unit": "m/s", "range": "> 0"})
    prior_surface: float = field(default=0.3, metadata={"unit": "—", "range": "> 0"})
    # (I-12): weight an update by sigma_e^2 / (sigma_e^2 + s^2), s the static friction
    # the identified levels allow at the current speeds (docs/identification.md §5)
    static_weighting: bool = field(default=False, metadata={"unit": "—", "range": "true or false"})
    # the data w = H_m z: "lag-corrected" (I-2b), z_hat plus the observer's innovation
    # terms averaged over the update interval; "applied" (I-2a), the disturbance the
    # observer applies, innovation sampled at the update (passes sensor noise);
    # docs/identification.md §3.1, §6.3
    disturbance_data: str = field(default="lag-corrected", metadata={
        "unit": "—", "range": "`lag-corrected` (I-2b) or `applied` (I-2a); docs/identification.md §3.1"})
    # (I-14): per-joint drive columns, armature a_j qdd_j and viscous damping d_j qd_j;
    # "auto": on unless the robot model's parameters include its drives (the A465's:
    # link plus reflected rotor inertia, viscous friction p13-p15)
    armature: object = field(default="auto", metadata={"unit": "—", "range": "true, false or `auto`"})
    damping: object = field(default="auto", metadata={"unit": "—", "range": "true, false or `auto`"})
    prior_armature: float = field(default=0.3, metadata={"unit": "kg m^2", "range": "> 0"})
    prior_damping: float = field(default=3.0, metadata={"unit": "N m s/rad", "range": "> 0"})
    # (I-15): the correction's hidden part (along J_phi^T at the current pose, which Q
    # removes from that pose's data) applied in the share of its variance the data explain;
    # "auto": on arms in 3-D with one constraint, off on planar arms (the paper's runs)
    hidden_weighting: object = field(default="auto", metadata={"unit": "—", "range": "true, false or `auto`"})

    def __post_init__(self):
        validate.positive(self, "filter_rate", allowed="allowed: a positive number of 1/s")
        validate.positive(self, "horizon", allowed="allowed: a positive number of s")
        validate.integer(self, "update_every", minimum=1, maximum=100000,
                         allowed="allowed: an integer number of control periods from 1 to 100000")
        validate.number(self, "start", minimum=0.0, allowed="allowed: a time >= 0 s")
        _boolean(self, "coulomb")
        validate.positive(self, "coulomb_speed", allowed="allowed: a positive number of rad/s")
        validate.positive(self, "prior_relative", "prior_coulomb", "residual_level")
        validate.number(self, "friction_gate", minimum=0.0, allowed="allowed: a speed >= 0 rad/s (0: off)")
        _boolean(self, "surface_friction")
        _boolean(self, "static_weighting")
        validate.positive(self, "surface_speed", allowed="allowed: a positive number of m/s")
        validate.positive(self, "prior_surface")
        validate.string(self, "disturbance_data", choices=DISTURBANCE_DATA)
        for name in ("armature", "damping", "hidden_weighting"):
            value = getattr(self, name)
            if not (isinstance(value, (bool, np.bool_)) or value == "auto"):
                raise ConfigError(validate.path(self, name), value,
                                  "allowed: true, false or 'auto'")
        validate.positive(self, "prior_armature", "prior_damping")

    def drive_columns(self, robot) -> tuple:
        """(armature, damping): whether theta has the drive columns (I-14) on `robot`
        ("auto": unless the model's own parameters include its drives)."""
        included = bool(getattr(robot, "drives_in_model", False))
        return tuple(bool(value) if value != "auto" else not included
                     for value in (self.armature, self.damping))

    def weights_hidden(self, robot, constraints=1) -> bool:
        """Whether the correction's hidden part is weighted by its data share (I-15) on
        `robot` with `constraints` rows ("auto": on an arm in 3-D with one constraint;
        the weighting is written for m = 1, refused above it)."""
        if self.hidden_weighting == "auto":
            return bool(getattr(robot, "spatial", False)) and constraints == 1
        if self.hidden_weighting and constraints != 1:
            raise ConfigError("observer.identification.hidden_weighting", True,
                              f"allowed: false or 'auto' on a surface of {constraints} "
                              "constraints (the weighting is written for one)")
        return bool(self.hidden_weighting)

    def forgetting(self, control_period) -> float:
        """rho of (I-6); ConfigError if the horizon is not longer than one update."""
        step = self.update_every * control_period
        if not self.horizon > step:
            raise ConfigError("observer.identification.horizon", self.horizon,
                              f"must exceed update_every x control period = {step:g} s")
        if not self.filter_rate * control_period < 1.0:
            raise ConfigError("observer.identification.filter_rate", self.filter_rate,
                              f"too fast for the control period {control_period:g} s "
                              "(needs filter_rate x T < 1)")
        return 1.0 - step / self.horizon

    def update_weight(self, control_period) -> float:
        """gamma of (I-6): an update stands for the M T seconds of data since the last, in
        units of RESIDUAL_PERIOD (the time residual_level refers to), so that the balance of
        data and prior R0 does not depend on how often the fit is updated."""
        return self.update_every * control_period / RESIDUAL_PERIOD

    def prior_information(self, p_model, n, armature=False, damping=False) -> np.ndarray:
        """Diagonal of R0 (I-6): (sigma_e / sigma_theta)^2 per entry of theta = (Delta_p,
        f_c[, mu][, armature][, damping]).

        A parameter whose believed value is 0 gets the prior of the largest one scaled by
        1e-3 (a zero entry of p would otherwise get infinite information)."""
        scale = np.abs(np.asarray(p_model, float))
        floor = 1e-3 * float(np.max(scale)) if np.max(scale) > 0 else 1.0
        sigma = np.concatenate([self.prior_relative * np.maximum(scale, floor),
                                np.full(n, self.prior_coulomb),
                                [self.prior_surface] if self.surface_friction else [],
                                np.full(n if armature else 0, self.prior_armature),
                                np.full(n if damping else 0, self.prior_damping)])
        return (self.residual_level / sigma) ** 2


def normal_force_bound(J, normal_xy, coulomb, recovery="eq25"):
    """(I-9) / (I-10): the largest |lam_hat - lam| a static friction torque in the box
    |tau_s,j| <= f_c,j can cause at a standstill pose with Jacobian J (3, n).

    eq25: lam_hat = c . w with c the row of eq. (25) (J_phi_x J^-T for a square J), so the
    worst tau_s gives sum_j |c_j| f_c,j; least squares (I-10): c = J_phi / |J_phi|^2."""
    J = np.asarray(J, float)
    n = J.shape[1]
    J_phi = np.asarray(normal_xy, float) @ J[:2]
    if recovery == "eq25":
        m = 3 if n >= 3 else 2
        Jm = J[:m]
        u_row = np.linalg.solve(Jm @ Jm.T, Jm)  # u = (J J^T)^-1 J w
        c = np.asarray(normal_xy, float) @ u_row[:2]
    else:
        c = J_phi / (J_phi @ J_phi)
    return float(np.abs(c) @ np.asarray(coulomb, float))


def information_along(robot, surface, q, qd, qdd, t, coulomb_speed=0.02, scale=None):
    """Identifiability along a path (docs/identification.md §3): the projected regressor
    Phi_Q = Q(q) [Y(q, qd, qd, qdd) | diag tanh(qd / v_c)] S at each sample, and the
    information G(t) = int_0^t Phi_Q^T Phi_Q dt at every sample (len(t), n_theta, n_theta).

    S = diag(scale) (default |p_nominal| and 1 N m per Coulomb level), so that singular
    values compare relative errors. Uses only the path (a design quantity), no plant run."""
    n = robot.n
    if scale is None:
        scale = np.concatenate([np.abs(robot.p_nominal), np.ones(n)])
    G = np.zeros((len(t), len(scale), len(scale)))
    acc = np.zeros((len(scale), len(scale)))
    dt = np.diff(t, prepend=t[0])
    for k in range(len(t)):
        Y = robot.Y(q[k], qd[k], qd[k], qdd[k])
        Phi = np.hstack([Y, np.diag(np.tanh(qd[k] / coulomb_speed))]) * scale
        QP = surface.Q(robot, q[k]) @ Phi
        acc = acc + dt[k] * QP.T @ QP
        G[k] = acc
    return G


__all__ = ["IdentificationConfig", "information_along", "normal_force_bound"]
