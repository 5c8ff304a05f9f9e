"""Property-based tests of the scenario loader (issue 6): whatever it is fed - random
values, keys and types, random or damaged TOML text, random --set overrides - it returns
a Scenario or raises the one documented exception, ConfigError; and what it accepts
round-trips exactly through `dumps_scenario`. prepare(), the physics validation at the
edge, obeys the same rule for any well-typed scenario.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sensorless import ConfigError, scenarios
from sensorless.config import Scenario
from sensorless.configio import (
    dumps_scenario,
    load_scenario_file,
    parse_override,
    scenario_from_dict,
    to_dict,
)
from sensorless.simulate import prepare

SETTINGS = settings(max_examples=200, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


def _flatten(table, prefix=""):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


DEFAULT = to_dict(Scenario())
LEAVES = dict(_flatten(DEFAULT))  # dotted key -> default value
SECTIONS = sorted({key.rsplit(".", 1)[0] for key in LEAVES if "." in key})
KEYS = sorted(LEAVES) + ["observer.poles", "observer.gains"]  # optional, absent by default

# --- strategies ----------------------------------------------------------------------------

scalars = st.one_of(
    st.none(), st.booleans(),
    st.integers(), st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.dates(), st.datetimes(),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.text(max_size=12), inner, max_size=5)), max_leaves=12)
keys = st.one_of(st.sampled_from(KEYS + SECTIONS), st.text(max_size=15))


def set_path(table, dotted, value):
    parts = dotted.split(".")
    for part in parts[:-1]:
        if not isinstance(table.get(part), dict):
            table[part] = {}
        table = table[part]
    table[parts[-1]] = value


@st.composite
def mutated_scenarios(draw):
    """The default scenario's dict with a few random keys set to random values (or dropped)."""
    data = to_dict(Scenario())
    for _ in range(draw(st.integers(1, 4))):
        key = draw(keys)
        if draw(st.booleans()):
            set_path(data, key, draw(values))
        else:
            parts = key.split(".")
            table = data
            for part in parts[:-1]:
                table = table.get(part, {}) if isinstance(table, dict) else {}
            if isinstance(table, dict):
                table.pop(parts[-1], None)
    return data


def well_typed(default):
    """A value of the same type as `default` (any size, any sign, any text)."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(min_value=-5, max_value=10**6)
    if isinstance(default, float):
        return st.floats(allow_nan=False, allow_infinity=False, width=64)
    if isinstance(default, str):
        # no lone surrogates: the loader refuses them by design (they cannot be written as TOML)
        return st.text(st.characters(blacklist_categories=("Cs",)), max_size=30)
    if isinstance(default, list):
        return st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=16)
    raise AssertionError(default)


# the name doubles as the default output folder and is printed: letters, digits, -_. only
FOLDER_NAMES = st.from_regex(r"[A-Za-z0-9._-]{1,30}", fullmatch=True).filter(
    lambda name: name not in (".", ".."))


@st.composite
def valid_dicts(draw):
    """Well-typed scenario dicts: what the loader must accept and round-trip."""
    data = to_dict(Scenario())
    for key in draw(st.lists(st.sampled_from(sorted(LEAVES)), max_size=8, unique=True)):
        set_path(data, key, draw(FOLDER_NAMES if key == "name" else well_typed(LEAVES[key])))
    return data


# --- the properties ------------------------------------------------------------------------


def loads_or_config_error(fn, *args):
    try:
        return fn(*args)
    except ConfigError as exc:
        message = str(exc)
        assert message and "\n" not in message, message  # one line for the CLI
        assert exc.field, message
        return None


@SETTINGS
@given(st.one_of(values, st.dictionaries(keys, values, max_size=6)))
def test_random_values_only_raise_config_error(data):
    loads_or_config_error(scenario_from_dict, data)


@SETTINGS
@given(mutated_scenarios())
def test_mutated_scenarios_only_raise_config_error(data):
    scenario = loads_or_config_error(scenario_from_dict, data)
    if scenario is not None:  # whatever it accepted must round-trip
        assert scenario_from_dict(tomllib.loads(dumps_scenario(scenario))) == scenario


@SETTINGS
@given(valid_dicts())
def test_valid_scenarios_round_trip_through_toml(data):
    # well-typed is not always valid: the config classes check ranges themselves
    scenario = loads_or_config_error(scenario_from_dict, data)
    if scenario is None:
        return
    text = dumps_scenario(scenario)
    again = scenario_from_dict(tomllib.loads(text))
    assert again == scenario
    assert dumps_scenario(again) == text  # and the text is a fixed point


@SETTINGS
@given(st.text(max_size=200))
def test_random_toml_text_only_raises_config_error(tmp_path, text):
    path = tmp_path / "random.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    loads_or_config_error(load_scenario_file, path)


@SETTINGS
@given(valid_dicts(), st.data())
def test_damaged_toml_only_raises_config_error(tmp_path, data, draw):
    """A valid file with characters deleted, inserted or replaced."""
    scenario = loads_or_config_error(scenario_from_dict, data)
    if scenario is None:
        return
    text = dumps_scenario(scenario)
    for _ in range(draw.draw(st.integers(1, 3))):
        i = draw.draw(st.integers(0, len(text)))
        j = draw.draw(st.integers(i, min(len(text), i + 5)))
        text = text[:i] + draw.draw(st.sampled_from(["", "[", "]", "=", '"', "\n", "x", "nan", "{"]))\
            + text[j:]
    path = tmp_path / "damaged.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_scenario_file(path)
    except ConfigError as exc:
        if "malformed TOML" in str(exc):
            assert "line" in str(exc)  # the parse error says where


@SETTINGS
@given(st.binary(max_size=100))
def test_random_bytes_only_raise_config_error(tmp_path, blob):
    path = tmp_path / "bytes.toml"
    path.write_bytes(blob)
    loads_or_config_error(load_scenario_file, path)


override_values = st.one_of(
    st.text(max_size=20),
    st.sampled_from(["nan", "inf", "-1", "0", "1e400", "[1,2,3]", "[]", "{a=1}", "true",
                     "'quoted'", "\"x", "1979-05-27", "[1, [2]]", "10" * 30]),
    st.floats().map(repr), st.integers().map(str))


@SETTINGS
@given(st.sampled_from(scenarios.names()),
       st.lists(st.tuples(keys, override_values), max_size=4),
       st.lists(st.text(max_size=25), max_size=2))
def test_scenarios_load_with_random_overrides_only_raises_config_error(name, pairs, raw):
    overrides = [f"{key}={value}" for key, value in pairs] + raw
    scenario = loads_or_config_error(scenarios.load, name, overrides)
    if scenario is not None:
        assert scenario_from_dict(tomllib.loads(dumps_scenario(scenario))) == scenario


@SETTINGS
@given(st.text(max_size=40))
def test_random_scenario_names_and_paths_only_raise_config_error(name):
    loads_or_config_error(scenarios.load, name)


@SETTINGS
@given(st.text(max_size=40))
def test_parse_override_only_raises_config_error(text):
    result = loads_or_config_error(parse_override, text)
    if result is not None:
        keys_, _ = result
        assert all(keys_)


# Numbers chosen to reach the edges of prepare()'s checks: zero, tiny, huge, negative.
edgy_floats = st.one_of(st.sampled_from([0.0, -1.0, 1e-300, 1e-9, 1e-3, 0.5, 1.0, 1e3, 1e9, 1e300]),
                        st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6))
PHYSICAL = [key for key, value in LEAVES.items()
            if isinstance(value, (float, list)) and key not in ("duration", "control_period")]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(PHYSICAL), edgy_floats), min_size=1, max_size=3),
       st.sampled_from(["paper-fig2-3", "paper-realistic"]))
def test_prepare_only_raises_config_error_on_well_typed_scenarios(changes, name):
    """Run times stay short: the duration is 0.2 s whatever else changes."""
    data = to_dict(dataclasses.replace(scenarios.load(name), duration=0.2))
    for key, number in changes:
        default = LEAVES[key]
        set_path(data, key, [number] * len(default) if isinstance(default, list) else number)
    scenario = loads_or_config_error(scenario_from_dict, data)  # ranges: the classes check
    if scenario is None:
        return
    with np.errstate(all="ignore"):
        loads_or_config_error(prepare, scenario)


# fields whose default is a word ("never", "auto") standing for a number not given
NUMBER_OR_WORD = {"plant.parameter_change.time", "faults.surface_vanishes", "faults.push_time",
                  "faults.glitch_time", "faults.freeze_time", "supervisor.contact_loss",
                  "supervisor.frozen_angle", "plant.brakes.torque"}


@pytest.mark.parametrize("key", sorted(LEAVES))
def test_every_leaf_rejects_a_wrong_type_by_its_dotted_name(key):
    """Deterministic companion: each field, given a value of the wrong kind, is named."""
    default = LEAVES[key]
    wrong = {"str": 1.5, "float": "x", "int": "x", "list": "x"}
    if key in NUMBER_OR_WORD:  # a number, or a word for "off"/"automatic": "x" is wrong
        default = 0.0
    kind = ("str" if isinstance(default, str) else "list" if isinstance(default, list)
            else "int" if isinstance(default, int) else "float")
    data = to_dict(Scenario())
    set_path(data, key, wrong[kind])
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    assert info.value.field == key
