"""3-D surface kinds (plane, sphere, cylinder): the compiled phi, normal and normal rate
against finite differences, the m = 1 general-form quantities, and the refusal of a 3-D
surface on a planar robot."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from sensorless import scenarios, surfaces
from sensorless.errors import ConfigError
from sensorless.simulate import prepare
from sensorless.surfaces_spatial import (Cylinder, CylinderConfig, Plane, PlaneConfig, Sphere,
                                         SphereConfig)


@njit(cache=True)
def _value(surface, x):
    return surfaces.constraint_value(surface, x)


@njit(cache=True)
def _normal(surface, x):
    n = surfaces.normal(surface, x)
    return np.array([n[0], n[1], n[2]])


@njit(cache=True)
def _rate(surface, x, xd):
    n = surfaces.normal_rate(surface, x, xd)
    return np.array([n[0], n[1], n[2]])


def _pose(p):
    """A spatial tool pose (p, then R row-major): the surfaces read p only."""
    return np.concatenate([p, np.eye(3).ravel()])


SURFACES = {
    "plane": Plane((0.1, -0.2, 0.3), (0.3, -0.4, 1.2)),
    "sphere-outside": Sphere((0.4, 0.1, 0.2), 0.25, "outside"),
    "sphere-inside": Sphere((0.4, 0.1, 0.2), 0.25, "inside"),
    "cylinder": Cylinder((0.5, 0.0, 0.1), (0.2, 1.0, -0.3), 0.15, "outside"),
    "cylinder-inside": Cylinder((0.5, 0.0, 0.1), (0.2, 1.0, -0.3), 0.15, "inside"),
}


def _points(surface, rng, count=20):
    """Points within 5 cm of the surface (away from the centre / axis singularity)."""
    out = []
    while len(out) < count:
        p = surface.project(rng.uniform(-0.2, 0.8, 3)) + rng.uniform(-0.05, 0.05, 3)
        if abs(surface.phi(p)) < 0.06:
            out.append(p)
    return out


@pytest.mark.parametrize("name", SURFACES)
def test_normal_is_the_gradient_of_phi(name):
    surface = SURFACES[name]
    bundle = surface.bundle()
    rng = np.random.default_rng(1)
    h = 1e-6
    for p in _points(surface, rng):
        fd = np.array([(_value(bundle, _pose(p + h * e)) - _value(bundle, _pose(p - h * e)))
                       / (2 * h) for e in np.eye(3)])
        n = _normal(bundle, _pose(p))
        # central differences: truncation h^2 |phi'''| ~ 1e-12 / r^2, rounding eps / h ~ 1e-10
        assert np.max(np.abs(n - fd)) < 1e-8
        assert abs(np.linalg.norm(n) - 1.0) < 1e-12  # unit: |grad| of a distance is 1
        assert _value(bundle, _pose(surface.project(p))) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", SURFACES)
def test_normal_rate_is_the_time_derivative_of_the_normal(name):
    surface = SURFACES[name]
    bundle = surface.bundle()
    rng = np.random.default_rng(2)
    h = 1e-6
    for p in _points(surface, rng):
        v = rng.normal(0.0, 0.5, 3)
        fd = (_normal(bundle, _pose(p + h * v)) - _normal(bundle, _pose(p - h * v))) / (2 * h)
        # same error budget as above, times |v| < 2 m/s
        assert np.max(np.abs(_rate(bundle, _pose(p), v) - fd)) < 2e-8


def test_sides_flip_phi_and_the_normal():
    """Inside a sphere phi > 0 near the centre and the normal points inwards."""
    inside, outside = SURFACES["sphere-inside"], SURFACES["sphere-outside"]
    p = np.array([0.4, 0.1, 0.3])  # 0.1 m from the centre, 0.15 m inside
    assert inside.phi(p) == pytest.approx(0.15) and outside.phi(p) == pytest.approx(-0.15)
    assert inside.gradient(p) == pytest.approx([0.0, 0.0, -1.0])


@njit(cache=True)
def _general_form(surface, x, J, J_phi, P, Q):
    surfaces.constraint_jacobian(surface, x, J, J_phi)
    surfaces.projectors(J_phi, P, Q)


@pytest.mark.parametrize("name", ["plane", "sphere-outside", "cylinder"])
def test_general_form_quantities_for_one_constraint(name):
    """Compiled J_phi = n^T J_v, P = J_phi^+ J_phi and Q = I - P (eq. 5) on a 6 x 7 Jacobian
    agree with numpy's pseudo-inverse, and Q removes exactly the normal motion."""
    surface = SURFACES[name]
    rng = np.random.default_rng(3)
    p = _points(surface, rng, 1)[0]
    J = rng.normal(size=(6, 7))
    J_phi, P, Q = np.zeros(7), np.zeros((7, 7)), np.zeros((7, 7))
    _general_form(surface.bundle(), _pose(p), J, J_phi, P, Q)
    n = surface.gradient(p)
    assert np.allclose(J_phi, n @ J[0:3], rtol=0, atol=1e-14)
    row = J_phi[None, :]
    assert np.allclose(P, np.linalg.pinv(row) @ row, rtol=0, atol=1e-13)  # rounding of pinv
    qd = rng.normal(size=7)
    assert abs(n @ (J[0:3] @ (Q @ qd))) < 1e-13  # Q qd does not move the point off the surface


@pytest.mark.parametrize("bad, field", [
    ({"kind": "sphere", "radius": -1.0}, "surface.radius"),
    ({"kind": "sphere", "side": "above"}, "surface.side"),
    ({"kind": "cylinder", "direction": [0.0, 0.0, 0.0]}, "surface.direction"),
    ({"kind": "plane", "point": [0.0, 1.0]}, "surface.point"),
])
def test_bad_geometry_is_refused(bad, field):
    from sensorless.surfaces import SurfaceConfig
    with pytest.raises(ConfigError) as err:
        SurfaceConfig(**bad)
    assert err.value.field == field


def test_spatial_surface_on_planar_robot_is_refused(tmp_path):
    scenario = dataclasses.replace(scenarios.load("paper-fig2-3"), surface=PlaneConfig())
    with pytest.raises(ConfigError, match="surface.kind") as err:
        prepare(scenario)
    assert "planar" in str(err.value)
    text = scenarios.REGISTRY["planar-2link-line"].read_text()
    path = tmp_path / "sphere.toml"
    path.write_text(text + '\n[surface]\nkind = "sphere"\nradius = 0.3\n')
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "sensorless", "run", str(path), "--out",
                           str(out)], capture_output=True, text=True)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sensorless: error: surface.kind: got 'sphere'")
    assert not out.exists()  # nothing left on disk


def test_configs_build_their_geometry():
    cyl = CylinderConfig(point=[0.5, 0.0, 0.0], direction=[0.0, 0.0, 2.0], radius=0.1).build()
    assert cyl.phi([0.7, 0.0, 3.0]) == pytest.approx(0.1)  # the axis length does not count
    sph = SphereConfig(centre=[0.0, 0.0, 1.0], radius=0.5, side="inside").build()
    assert sph.phi([0.0, 0.0, 1.0]) == pytest.approx(0.5)
