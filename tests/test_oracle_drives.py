"""The oracle's lumped disturbance z1 = H^-1 J_phi^T lam (eq. 10) with the plant's own
inertia: H(q) + diag(a) where the plant has drive armature a the model lacks. One period of
the compiled loop on the A465 (the oracle reads the truth at t = 0)."""

import dataclasses

import numpy as np
import pytest

from sensorless import scenarios
from sensorless.loop import closed_loop
from sensorless.simulate import loop_arguments, prepare


def _truth_at_start(armature):
    sc = scenarios.load("paper-fig2-3", ['observer.kind="oracle"', "duration=0.01",
                                         f"plant.unmodelled.armature={list(armature)}"])
    prep = prepare(sc)
    args = loop_arguments(prep, keep=False)
    refs = args.references
    one = type(refs)(*(np.ascontiguousarray(a[:1]) for a in refs))
    closed_loop(args._replace(references=one))
    n = prep.robot.n
    state = args.observer.state
    q = prep.references.q_des[0]
    return prep, q, state[n:2 * n].copy(), float(state[2 * n])


@pytest.mark.parametrize("armature", [(0.0, 0.0, 0.0), (0.1, 0.05, 0.02)])
def test_the_oracles_disturbance_uses_the_plants_inertia(armature):
    prep, q, z, lam = _truth_at_start(armature)
    H = prep.robot.H(q, prep.p_schedule[0]) + np.diag(armature)
    J_phi = prep.surface.J_phi(prep.robot, q)
    assert lam > 1.0  # in contact: the identity below is not 0 = 0
    # (H + diag(a)) z = J_phi^T lam to the round-off of two Cholesky solves (H ~ 1 kg m^2)
    np.testing.assert_allclose(H @ z, J_phi * lam, rtol=1e-10, atol=1e-10 * abs(lam))


def test_without_armature_the_oracle_is_unchanged():
    # armature 0.1 kg m^2 on joint 3 (H_33 = 0.023 kg m^2) changes z3 by far more than the
    # tolerance above: the test above can fail if the armature were ignored
    _, _, z0, lam0 = _truth_at_start((0.0, 0.0, 0.0))
    prep, q, z1, lam1 = _truth_at_start((0.0, 0.0, 0.1))
    H = prep.robot.H(q, prep.p_schedule[0])
    J_phi = prep.surface.J_phi(prep.robot, q)
    assert np.max(np.abs(z1 - np.linalg.solve(H, J_phi * lam1))) > 1e-3 * np.max(np.abs(z1))
