"""The config dataclasses check themselves (issue 10, item 10): the library refuses what the
file loader refuses, with the same one-line ConfigError naming the field."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from sensorless import ConfigError, kinds
from sensorless.actuation import ActuationConfig
from sensorless.config import (ContactConfig, ModelErrorConfig, ParameterChange, PlantConfig,
                               Scenario, SurfaceConfig)
from sensorless.configio import scenario_from_dict
from sensorless.controllers import ControllerConfig
from sensorless.observers import ObserverConfig
from sensorless.sensing import SensingConfig

SECTIONS = [*kinds.CONFIGS["surface"].values(), *kinds.CONFIGS["trajectory"].values(),
            *kinds.CONFIGS["force"].values(), ParameterChange,
            ContactConfig, PlantConfig, ModelErrorConfig, SensingConfig, ActuationConfig,
            *kinds.CONFIGS["observer"].values(), *kinds.CONFIGS["controller"].values()]


def _numeric_fields(cls):
    """(name, default) of the fields whose default is a number or a list of numbers."""
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, float) or (isinstance(default, int) and not isinstance(default, bool)):
            yield f.name, default
        elif isinstance(default, tuple) and default and isinstance(default[0], float):
            yield f.name, default


CASES = [(cls, name, default) for cls in SECTIONS for name, default in _numeric_fields(cls)]


def _field(cls, name):
    return f"{cls.SECTION}.{name}"


@pytest.mark.parametrize("cls, name, default", CASES,
                         ids=[f"{c.__name__}.{n}" for c, n, _ in CASES])
def test_nan_bool_complex_and_text_are_refused_by_every_numeric_field(cls, name, default):
    for bad in (math.nan, True, 1 + 2j, "3", None if not isinstance(default, tuple) else [math.nan]):
        if bad is None:
            continue
        value = ([bad] * len(default) if isinstance(default, tuple) and not isinstance(bad, list)
                 else bad)
        with pytest.raises(ConfigError) as info:
            cls(**{name: value})
        assert info.value.field == _field(cls, name)
        assert "\n" not in str(info.value)


def test_numpy_scalars_are_numbers_and_numpy_integers_are_integers():
    observer = ObserverConfig(order=np.int64(3), omega0=np.float32(40.0))
    assert observer.order == 3 and type(observer.order) is int
    assert observer.omega0 == 40.0 and type(observer.omega0) is float
    assert PlantConfig(substeps=np.int32(2)).substeps == 2
    assert ModelErrorConfig(seed=np.uint8(7)).seed == 7
    for bad in (np.float64(2.0), 2.0, True, np.bool_(True)):  # not integers
        with pytest.raises(ConfigError, match="observer.order: .*expected an integer"):
            ObserverConfig(order=bad)


@pytest.mark.parametrize("build, field", [
    (lambda: ControllerConfig(K_d="abc"), "controller.K_d"),
    (lambda: ControllerConfig(K_d=-5), "controller.K_d"),
    (lambda: ControllerConfig(Gamma_inv=[0.5, None]), "controller.Gamma_inv"),
    (lambda: Scenario(plant=3), "plant"),
    (lambda: Scenario(observer={"kind": "gpi"}), "observer"),
    (lambda: Scenario(duration=[1.0]), "duration"),
    (lambda: ObserverConfig(kind=3), "observer.kind"),
    (lambda: ObserverConfig(kind="kalman"), "observer.kind"),
    (lambda: SensingConfig(delay_periods="1"), "sensing.delay_periods"),
    (lambda: ObserverConfig(poles=[-50.0, "x", -50.0, -50.0]), "observer.poles"),
])
def test_wrong_types_are_a_config_error_naming_the_field(build, field):
    with pytest.raises(ConfigError) as info:
        build()
    assert info.value.field == field


def test_never_is_spelled_out_and_nan_or_negative_times_are_refused():
    assert ParameterChange().time == "never" and not ParameterChange().happens
    assert ParameterChange(time=2.5).happens
    for bad in (math.nan, -1.0, math.inf, "later"):
        with pytest.raises(ConfigError, match="plant.parameter_change.time"):
            ParameterChange(time=bad)


@pytest.mark.parametrize("section, key, value", [
    ("observer", "omega0", -1.0), ("observer", "order", 9), ("controller", "eta", -0.1),
    ("plant", "substeps", 0), ("plant.contact", "stiffness", 0.0),
    ("model_error", "relative", 1.5), ("sensing", "seed", -1),
])
def test_library_and_file_loader_give_the_same_message(section, key, value):
    """One source of validation: the same ConfigError whether from a table or a call."""
    table = {}
    inner = table
    for part in section.split("."):
        inner = inner.setdefault(part, {})
    inner[key] = value
    with pytest.raises(ConfigError) as from_file:
        scenario_from_dict(tomllib.loads(_toml(table)))
    with pytest.raises(ConfigError) as from_library:
        scenario_from_dict(table)  # the same dict, not through TOML
    assert str(from_file.value) == str(from_library.value)
    assert from_file.value.field == f"{section}.{key}"
    cls = {"observer": ObserverConfig, "controller": ControllerConfig, "plant": PlantConfig,
           "plant.contact": ContactConfig, "model_error": ModelErrorConfig,
           "sensing": SensingConfig}[section]
    with pytest.raises(ConfigError) as direct:
        cls(**{key: value})
    assert str(direct.value) == str(from_file.value)


def _toml(table, prefix=""):
    lines, subs = [], []
    for k, v in table.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{k} = {v!r}".replace("'", '"'))
    out = (f"[{prefix}]\n" if prefix and lines else "") + "\n".join(lines) + "\n"
    for k, v in subs:
        out += _toml(v, f"{prefix}.{k}" if prefix else k)
    return out
