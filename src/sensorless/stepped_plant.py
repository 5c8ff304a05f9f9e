"""A scenario's plant stepped one control period at a time from Python: "your robot" for a
per-step controller (`RealtimeController`) in examples, tests and benchmarks.

`ScenarioPlant(scenario)` is the plant `simulate` would integrate - our RK4 plant with the
scenario's contact, friction and unmodelled drives (`[plant.unmodelled]`), or MuJoCo for
``plant.engine = "mujoco"`` - started where `simulate` starts it (on the path's first pose,
pressed in by lam_des(0) on a compliant surface; MuJoCo's contact settled). Each
`period(tau)` holds tau over one control period. The controller must read only
`q` (the encoders); `qd` and the returned contact force are truth, for scoring.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .brakes import brake_step
from .robots import interface as rb


@njit(cache=True)
def _periods(robot, surface, q, qd, tau, p, params, h, substeps, work, q_next, qd_next,
             brakes, command):
    """`substeps` plant steps of h s with tau held (the loop's step 5); lam at the start.
    brakes, command: the engaged brakes (`brakes.Brakes`) and a bundle whose state commands
    them, or None."""
    lam0 = 0.0
    for sub in range(substeps):
        lam = rb.plant_step(robot, surface, rb.at(robot, q), q, qd, tau, p, params, h, work,
                            q_next, qd_next)
        if sub == 0:
            lam0 = lam
        brake_step(brakes, command, 0, h, q, q_next, qd_next)
        for j in range(q.shape[0]):
            q[j] = q_next[j]
            qd[j] = qd_next[j]
    return lam0


class ScenarioPlant:
    """The plant of a scenario, one control period per `period` call.

    Parameters
    ----------
    scenario : Scenario
        Whose robot, surface, contact and drives to simulate (its parameter change, if
        any, is not applied: the plant keeps its parameters before the change).
    """

    def __init__(self, scenario):
        from .simulate import loop_arguments, prepare

        self.prep = prep = prepare(scenario)
        args = loop_arguments(prep, keep=False)
        plant = args.plant
        self.control_period = float(plant.control_period)
        self._mujoco = None
        if scenario.plant.engine == "mujoco":
            from .mujoco_plant import MujocoPlant, check, model_xml

            robot, surface = prep.robot, prep.surface
            check(scenario, robot)
            q0 = plant.q
            self._mujoco = MujocoPlant(model_xml(prep, self.control_period),
                                       scenario.plant.mujoco.substeps, q0)
            self._mujoco.press(robot.N(q0, np.zeros_like(q0)) - surface.J_phi(robot, q0)
                               * max(float(args.references.lam_des[0]), 0.0))
            return
        self._robot, self._surface = args.robot, args.surface
        self._q, self._qd = plant.q.copy(), plant.qd.copy()
        self._p, self._params = plant.p_schedule[0].copy(), plant.params
        self._h = self.control_period / plant.substeps
        self._substeps = int(plant.substeps)
        self._work = plant.work
        self._next = (np.zeros_like(self._q), np.zeros_like(self._q))
        self._brakes = (None, None)  # no brakes engaged (`engage_brakes`)

    def engage_brakes(self):
        """The arm's holding brakes (`[plant.brakes]`, module `brakes`) hold from the next
        period on: an adapter calls this once the controller commands them
        (`RealtimeController.brakes`)."""
        from .brakes import BRAKE_SLOT, Brakes, brake_torques
        from .supervisor import Off

        torque = brake_torques(self.prep.scenario.plant.brakes, self.prep)
        if self._mujoco:
            self._mujoco.engage_brakes(torque)
            return
        robot = self.prep.robot
        inertia = (np.diag(robot.H(self._q, self._p)).copy()
                   + np.asarray(self.prep.scenario.plant.unmodelled.per_joint(robot.n)[0]))
        command = np.zeros(BRAKE_SLOT + 1)
        command[BRAKE_SLOT] = 1.0  # commanded from instant 0 of `_periods`' own clock
        self._brakes = (Brakes(torque, inertia, np.zeros(1)), Off(command))

    @property
    def q(self) -> np.ndarray:
        """The joint angles now, rad (a copy: what the encoders read)."""
        return (self._mujoco.q if self._mujoco else self._q).copy()

    @property
    def qd(self) -> np.ndarray:
        """The joint velocities now, rad/s (truth, a copy)."""
        return (self._mujoco.qd if self._mujoco else self._qd).copy()

    def period(self, tau) -> float:
        """Hold tau over one control period.

        Parameters
        ----------
        tau : array_like, shape (n,)
            The joint torque, N m.

        Returns
        -------
        float
            The true contact force at the start of the period, N (truth, for scoring).
        """
        tau = np.ascontiguousarray(tau, dtype=float)
        if self._mujoco:
            return float(self._mujoco.period(tau)[0])
        return float(_periods(self._robot, self._surface, self._q, self._qd, tau, self._p,
                              self._params, self._h, self._substeps, self._work, *self._next,
                              *self._brakes))
