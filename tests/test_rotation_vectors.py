"""tasks_spatial.rotation_vector (a compiled loop over N matrices) against scipy's
`Rotation.from_matrix(R).as_rotvec()` and against the rotation vector each matrix was
built from: random rotations, angles near 0 and near pi, exactly pi (the one angle where
w and -w are the same rotation)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sensorless.tasks_spatial import rotation_vector

# float64 products of O(1) entries: ~1e-16 each; 4e-15 rad leaves room for the atan2 and
# the normalisation (a few ulps of pi)
TOL = 4e-15


def _axes(rng, count):
    axes = rng.normal(size=(count, 3))
    return axes / np.linalg.norm(axes, axis=1)[:, None]


def _rotvecs():
    rng = np.random.default_rng(5)
    parts = [Rotation.random(4000, random_state=6).as_rotvec()]
    for angle in (1e-12, 1e-6, 1e-3, 0.5, 2.0, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-8,
                  np.pi - 1e-10, np.pi - 1e-14):
        parts.append(_axes(rng, 300) * angle)
    parts.append(np.zeros((1, 3)))
    return np.concatenate(parts)


def test_agrees_with_scipy_and_with_the_truth():
    w = _rotvecs()
    R = Rotation.from_rotvec(w).as_matrix()
    ours = rotation_vector(R)
    assert np.max(np.abs(ours - Rotation.from_matrix(R).as_rotvec())) <= TOL
    # against the vector R was built from: the matrix's own round-off (~1e-16 per
    # entry) divided by sin(angle) near pi (1e-14 at pi - 1e-14 gives an axis error
    # ~1e-2 relative, the matrix no longer resolves it), so below pi - 1e-8 only
    resolved = np.linalg.norm(w, axis=1) < np.pi - 1e-9
    assert np.max(np.abs(ours[resolved] - w[resolved])) <= 1e-7
    assert np.max(np.abs(ours[np.linalg.norm(w, axis=1) < 3.0] - w[np.linalg.norm(w, axis=1)
                                                                      < 3.0])) <= 1e-13


def test_exactly_pi_and_shapes():
    """At pi the vector is pi times the axis or its opposite (the same rotation); a single
    matrix gives (3,), a stack keeps its leading shape."""
    for axis in np.eye(3).tolist() + [[0.6, 0.0, -0.8], [1 / 3, 2 / 3, 2 / 3]]:
        axis = np.array(axis)
        R = 2.0 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
        r = rotation_vector(R)
        assert r.shape == (3,)
        assert min(np.max(np.abs(r - np.pi * axis)), np.max(np.abs(r + np.pi * axis))) <= TOL
        assert np.allclose(Rotation.from_rotvec(r).as_matrix(), R, atol=1e-15)
    stack = Rotation.random(12, random_state=1).as_matrix().reshape(3, 4, 3, 3)
    assert rotation_vector(stack).shape == (3, 4, 3)
    assert rotation_vector(np.eye(3)).tolist() == [0.0, 0.0, 0.0]
