"""Force and trajectory profiles as registered kinds (forces/, moves/): what they evaluate,
how the loader picks and refuses them, and that the paper's scenarios keep their meaning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sensorless import forces, moves, scenarios
from sensorless.configio import scenario_from_dict, to_dict
from sensorless.errors import ConfigError
from sensorless.simulate import prepare


def test_paper_force_profile_is_eq47():
    force = forces.ForceConfig()  # the default kind
    assert force.kind == "paper-eq47"
    t = np.array([0.0, 1.0, 6.0, 6.0 + 1e-9, 9.0])
    # eq. (47) written out independently of the kind's code
    expected = [12.0,
                12.0 + 50.0 * (1.0 - math.exp(-0.5)) + 15.0 * math.sin(math.pi / 2.0),
                12.0 + 50.0 * (1.0 - math.exp(-3.0)) + 15.0 * math.sin(3.0 * math.pi),
                60.0, 60.0]
    np.testing.assert_allclose(force(t), expected, rtol=0, atol=1e-12)  # float64 round-off


def test_quintic_line_is_rest_to_rest_and_its_rates_are_its_derivatives():
    move = moves.TrajectoryConfig()  # the default kind
    assert move.kind == "quintic-line"
    t = np.linspace(0.0, 7.0, 70001)
    s, sd, sdd = move.arc_length(t)
    assert s[0] == move.s_start and abs(s[-1] - (move.s_start + move.length)) < 1e-15
    assert sd[0] == 0.0 and sdd[0] == 0.0 and np.all(sd[t > move.duration] == 0.0)
    # the rates integrate back (trapezoid, step 1e-4 s: error ~ h^2 max|sddd| ~ 1e-8)
    ds = np.concatenate([[0.0], np.cumsum(0.5 * (sd[1:] + sd[:-1]) * np.diff(t))])
    np.testing.assert_allclose(s - s[0], ds, atol=1e-8)
    dsd = np.concatenate([[0.0], np.cumsum(0.5 * (sdd[1:] + sdd[:-1]) * np.diff(t))])
    np.testing.assert_allclose(sd, dsd, atol=1e-7)


def test_loader_picks_the_class_by_kind_and_names_the_owner_of_a_foreign_setting():
    sc = scenario_from_dict({"force": {"kind": "constant", "value": 30.0}})
    assert type(sc.force) is forces.REGISTRY["constant"]
    np.testing.assert_array_equal(sc.force(np.array([0.0, 5.0])), [30.0, 30.0])
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({"force": {"kind": "constant", "t_switch": 3.0}})
    message = str(info.value)
    assert info.value.field == "force.t_switch" and "'paper-eq47'" in message
    assert "\n" not in message
    with pytest.raises(ConfigError) as info:  # the library refuses it the same way
        forces.ForceConfig(kind="constant", rise=1.0)
    assert info.value.field == "force.rise" and "'paper-eq47'" in str(info.value)
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({"trajectory": {"kind": "helix"}})
    assert info.value.field == "trajectory.kind" and "'quintic-line'" in str(info.value)


def test_changing_the_force_kind_by_override_drops_the_old_kinds_settings():
    sc = scenarios.load("paper-fig2-3", ["force.kind=constant", "force.value=25"])
    assert sc.force.kind == "constant" and sc.force.value == 25.0


@pytest.mark.parametrize("name", scenarios.names())
def test_scenario_files_keep_their_profiles_and_round_trip(name):
    sc = scenarios.load(name)
    if sc.task is None:  # planar robots follow [trajectory]; spatial ones their [task]
        assert sc.trajectory.kind == "quintic-line"
    assert sc.force.kind in forces.REGISTRY
    assert scenario_from_dict(to_dict(sc)) == sc


def test_paper_references_are_eq47_along_the_quintic_line():
    prep = prepare(scenarios.load("paper-fig2-3"))
    refs = prep.references
    np.testing.assert_array_equal(refs.lam_des, forces.ForceConfig()(refs.t))
    # the tool path: s(t) along the line from its reference point, at -22 degrees
    s, _, _ = moves.TrajectoryConfig().arc_length(refs.t)
    surface = prep.surface
    px, py = surface.point(s)
    np.testing.assert_allclose(refs.x_des[:, 0], px, atol=1e-15)
    np.testing.assert_allclose(refs.x_des[:, 1], py, atol=1e-15)
    np.testing.assert_allclose(refs.x_des[:, 2], math.radians(-22.0), atol=1e-15)
