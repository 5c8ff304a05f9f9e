"""A study file: a base scenario, axes of dotted settings, and the metrics to keep.

    [study]
    base = "paper-fig2-3"          # a registered scenario or a scenario file
    combine = "grid"               # or "zip" (the value axes, element by element)
    samples = 0                    # > 0: random members for the random axes
    seed = 1
    keep = ["rms_force_tracking_N", "max_tip_position_error_mm"]

    [fixed]                        # settings every member shares (dotted, as --set)
    duration = 2.5

    [axes]
    "observer.omega0" = { logspace = [1.0, 2.6, 12] }
    "sensing.noise_std_deg" = { linspace = [0.0, 0.01, 5], per_joint = true }
    "model_error.seed" = { integers = [0, 999] }

An axis is a list of values, or a table: {values = [...]}, {linspace = [a, b, n]},
{logspace = [a, b, n]} (10^a .. 10^b), or a random axis {uniform = [lo, hi]},
{normal = [mean, std]}, {loguniform = [lo, hi]}, {integers = [lo, hi]} (both ends
included). `per_joint = true` gives every joint of a per-joint setting the same value.
Members: the value axes combined (grid: every combination; zip: equal lengths, taken
together), times `samples` random draws of the random axes (seeded by `seed`).
`load_study` resolves and validates every member before anything runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import scenarios
from ..configio import apply_overrides, dumps_scenario, parse_override
from ..errors import ConfigError
from ..loop import N_STATS
from ..metrics import SPEC_WINDOWS, from_streamed
from ..simulate import prepare

VALUE_KINDS = ("values", "linspace", "logspace")
RANDOM_KINDS = ("uniform", "normal", "loguniform", "integers")
COMBINE = ("grid", "zip")
STUDY_KEYS = ("base", "description", "combine", "samples", "seed", "keep")
MAX_MEMBERS = 1_000_000  # default of load_study(max_members=) and `sweep --max-members`
MAX_STUDY_BYTES = 1 << 20  # a study file is a few lines; a bigger one is refused unread
MAX_EXPONENT = 308  # logspace: 10**308 is the largest power of ten a float64 holds


def metric_names() -> tuple[str, ...]:
    """The per-window figures a study may keep: the keys of metrics.json's window rows
    (`metrics.from_streamed`, as simulate_batch reports them)."""
    row = from_streamed(np.ones((len(SPEC_WINDOWS) + 1, N_STATS)), SPEC_WINDOWS[:1],
                        end_time=1.0)[0]
    return tuple(k for k in row if k not in ("start", "end", "window"))


def window_label(window) -> str:
    """'0.5-2.5' for a spec window, 'run' for the whole run."""
    return "run" if window is None else f"{window[0]:g}-{window[1]:g}"


def metric_columns(keep) -> list[str]:
    """One column per kept metric and window: NAME@0-0.5, ..., NAME@run."""
    return [f"{name}@{window_label(w)}" for name in keep for w in (*SPEC_WINDOWS, None)]


def _toml(value) -> str:
    """A Python value as the TOML text --set parses back to it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return repr(value) if math.isfinite(value) else ("nan" if value != value else
                                                         ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string for everything json escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise ConfigError("value", value, "allowed: a number, string, boolean or list of them")


def _number(path, value, what="a number"):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(path, value, f"expected {what}")
    return value


@dataclass(frozen=True)
class Axis:
    """One dotted setting and how its values are made."""

    setting: str
    kind: str  # one of VALUE_KINDS or RANDOM_KINDS
    spec: tuple  # the values (value kinds), or the distribution's two numbers
    per_joint: bool = False

    @property
    def random(self) -> bool:
        return self.kind in RANDOM_KINDS

    def count(self) -> int | None:
        """How many values a value axis gives (without making them); None for a random axis."""
        if self.random:
            return None
        return len(self.spec) if self.kind == "values" else self.spec[2]

    def values(self) -> list:
        if self.kind == "values":
            return list(self.spec)
        a, b, n = self.spec
        grid = np.linspace(a, b, n) if self.kind == "linspace" else np.logspace(a, b, n)
        return [float(v) for v in grid]

    def draw(self, rng, n) -> list:
        a, b = self.spec
        if self.kind == "uniform":
            return [float(v) for v in rng.uniform(a, b, n)]
        if self.kind == "normal":
            return [float(v) for v in rng.normal(a, b, n)]
        if self.kind == "loguniform":
            return [float(v) for v in np.exp(rng.uniform(math.log(a), math.log(b), n))]
        return [int(v) for v in rng.integers(a, b, n, endpoint=True)]


def parse_axis(setting, raw) -> Axis:
    path = f"axes.{setting}"
    try:
        parse_override(f"{setting}=0")
    except ConfigError:
        raise ConfigError(path, raw, "expected a dotted setting such as observer.omega0") from None
    if isinstance(raw, list):
        raw = {"values": raw}
    if not isinstance(raw, dict):
        raise ConfigError(path, raw, "expected a list of values or a table such as "
                                     "{linspace = [a, b, n]} or {uniform = [lo, hi]}")
    per_joint = raw.get("per_joint", False)
    if not isinstance(per_joint, bool):
        raise ConfigError(f"{path}.per_joint", per_joint, "expected true or false")
    kinds = [k for k in raw if k != "per_joint"]
    unknown = [k for k in kinds if k not in VALUE_KINDS + RANDOM_KINDS]
    if unknown or len(kinds) != 1:
        raise ConfigError(path, raw, "expected exactly one of "
                                     f"{', '.join(VALUE_KINDS + RANDOM_KINDS)} (and per_joint)")
    kind = kinds[0]
    spec = raw[kind]
    where = f"{path}.{kind}"
    if kind == "values":
        if not isinstance(spec, list) or not spec:
            raise ConfigError(where, spec, "expected a non-empty list of values")
        return Axis(setting, kind, tuple(spec), per_joint)
    if kind in ("linspace", "logspace"):
        if not isinstance(spec, list) or len(spec) != 3:
            raise ConfigError(where, spec, "expected [first, last, count]")
        a, b = (_number(where, v) for v in spec[:2])
        n = spec[2]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(where, spec, "expected [first, last, count] with a whole count >= 1")
        if kind == "logspace" and max(abs(a), abs(b)) > MAX_EXPONENT:
            raise ConfigError(where, spec, f"expected exponents from -{MAX_EXPONENT} to "
                                           f"{MAX_EXPONENT} (10^first .. 10^last must be "
                                           "finite, non-zero floats)")
        return Axis(setting, kind, (a, b, n), per_joint)
    names = {"uniform": "[low, high]", "normal": "[mean, std]", "loguniform": "[low, high]",
             "integers": "[low, high]"}
    if not isinstance(spec, list) or len(spec) != 2:
        raise ConfigError(where, spec, f"expected {names[kind]}")
    if kind == "integers":
        if any(isinstance(v, bool) or not isinstance(v, int) for v in spec) or spec[0] > spec[1]:
            raise ConfigError(where, spec, "expected [low, high], whole numbers, low <= high")
        if not -2**63 <= spec[0] <= spec[1] < 2**63 - 1:  # what numpy draws (int64)
            raise ConfigError(where, spec, f"expected [low, high] from {-2**63} to {2**63 - 2}")
        return Axis(setting, kind, tuple(spec), per_joint)
    a, b = (_number(where, v) for v in spec)
    if kind == "normal" and b < 0:
        raise ConfigError(where, spec, "expected [mean, std] with std >= 0")
    if kind != "normal" and not a <= b:
        raise ConfigError(where, spec, "expected [low, high] with low <= high")
    if kind == "loguniform" and a <= 0:
        raise ConfigError(where, spec, "expected [low, high] with 0 < low <= high")
    return Axis(setting, kind, (float(a), float(b)), per_joint)


@dataclass
class Study:
    """A validated study: its members' axis values, scenarios' hashes and settings."""

    name: str
    base: str
    description: str
    combine: str
    samples: int
    seed: int
    keep: tuple
    fixed: dict
    axes: tuple  # Axis, in file order
    points: list = field(default_factory=list)  # per member: axis values (file order)
    hashes: list = field(default_factory=list)  # per member: hash of its resolved scenario
    scenarios: list = field(default_factory=list)  # per member: the resolved Scenario, its
    # unvaried sections shared with the other members (`_intern`)

    @property
    def axis_names(self) -> list[str]:
        return [a.setting for a in self.axes]

    @property
    def monte_carlo(self) -> bool:
        return any(a.random for a in self.axes)

    def signature(self) -> dict:
        """What a results folder must agree on to be resumed: base, axes (names, which are
        random), keep, fixed. Axis values may change: new members run, stored ones are kept."""
        return {"base": self.base, "axes": self.axis_names,
                "random_axes": [a.setting for a in self.axes if a.random],
                "keep": list(self.keep), "fixed": {k: self.fixed[k] for k in sorted(self.fixed)}}


def member_hash(scenario) -> str:
    """Hash of the fully resolved member scenario (its TOML, as configio writes it), without
    its free-text description: `--set` notes the overrides there, and the same physics
    reached through a study axis or by hand must hash alike."""
    resolved = dataclasses.replace(scenario, description="")
    return hashlib.sha256(dumps_scenario(resolved).encode("utf-8")).hexdigest()[:20]


def _read(path: Path) -> dict:
    try:
        if path.is_file() and path.stat().st_size > MAX_STUDY_BYTES:
            raise ConfigError("study", str(path), f"larger than {MAX_STUDY_BYTES} bytes; a "
                              "study lists its axes as ranges ({linspace = [a, b, n]}), not values")
        text = path.read_text(encoding="utf-8")
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError("study", str(path), "no such file (or a name from 'sensorless sweep --list')") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError("study", str(path), f"cannot be read ({exc.__class__.__name__})") from None
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise ConfigError("study", str(path), "YAML needs PyYAML: pip install pyyaml") from None
        try:
            data = yaml.load(text, Loader=_study_yaml_loader(yaml, str(path)))
        except ConfigError as exc:  # an alias, deep nesting or a repeated key
            raise ConfigError("study", str(path), exc.allowed) from None
        except RecursionError:
            raise ConfigError("study", str(path), "nested too deeply") from None
        except (ValueError, OverflowError):
            raise ConfigError("study", str(path), "a value YAML cannot convert (too many digits?)") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"line {mark.line + 1}" if mark else "unknown line"
            raise ConfigError("study", str(path), f"malformed YAML at {where}") from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("study", str(path), f"malformed TOML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError("study", str(path), "expected tables [study] and [axes]")
    return data


def _study_yaml_loader(yaml, where):
    """The scenario files' YAML loader (no aliases: a 384-byte alias bomb expands to
    gigabytes; bounded nesting), refusing a key repeated in one mapping (PyYAML keeps
    the last one silently: a study with an axis written twice would run the other one)."""
    from ..configio import _yaml_loader

    class Loader(_yaml_loader(yaml, where)):
        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, (str, int, float, bool)) and key in seen:
                    raise ConfigError("study", where, f"the key {key!r} appears twice in one "
                                      f"table (line {key_node.start_mark.line + 1})")
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    return Loader


def _member_overrides(study, point):
    out = []
    for axis, value in zip(study.axes, point):
        if axis.per_joint:
            out.append(f"{axis.setting}={_toml([value] * study._joints[axis.setting])}")
        else:
            out.append(f"{axis.setting}={_toml(value)}")
    return out


def member_count(axes, combine, samples) -> int:
    """The number of members the axes make, computed from their counts alone (nothing is
    allocated): grid, the product of the value axes' counts; zip, their common count;
    times `samples` when there are random axes."""
    value_axes = [a for a in axes if not a.random]
    counts = [a.count() for a in value_axes]
    if combine == "zip" and counts:
        if len(set(counts)) > 1:
            raise ConfigError("study.combine", "zip", "needs value axes of equal length; got "
                              + ", ".join(f"{a.setting}: {n}" for a, n in zip(value_axes, counts)))
        combos = counts[0]
    else:
        combos = math.prod(counts)
    return combos * (samples if len(value_axes) < len(axes) else 1)


def check_member_count(axes, combine, samples, max_members=MAX_MEMBERS) -> int:
    """member_count, refused in one line above `max_members` (before anything is made)."""
    count = member_count(axes, combine, samples)
    if count > max_members:
        raise ConfigError("axes", f"{count} members",
                          f"allowed: at most {max_members} (the member limit: raise it with "
                          "'sweep --max-members N' or load_study(max_members=N))")
    return count


def _points(study, rng):
    value_axes = [a for a in study.axes if not a.random]
    random_axes = [a for a in study.axes if a.random]
    lists = [a.values() for a in value_axes]  # sizes checked by check_member_count
    if study.combine == "zip" and lists:
        combos = list(zip(*lists))
    else:
        combos = list(itertools.product(*lists))
    if random_axes:
        combos = [c for c in combos for _ in range(study.samples)]
        draws = [a.draw(rng, len(combos)) for a in random_axes]
    points = []
    for i, combo in enumerate(combos):
        values, r = iter(combo), 0
        point = []
        for a in study.axes:
            if a.random:
                point.append(draws[random_axes.index(a)][i])
            else:
                point.append(next(values))
        points.append(tuple(point))
        r += 1
    return points


def _refused(study, index, point, exc):
    """One line naming the axis (the one the error is about, else all) and its value."""
    named = [(a.setting, v) for a, v in zip(study.axes, point) if exc.field.startswith(a.setting)]
    if not named:
        named = list(zip(study.axis_names, point))
    axis, value = named[0] if len(named) == 1 else (", ".join(n for n, _ in named),
                                                    tuple(v for _, v in named))
    return ConfigError(f"axes.{axis}", value, f"member {index} is refused: {exc}")


def load_study(source, overrides=(), *, validate=True, max_members=MAX_MEMBERS) -> Study:
    """Read a study (a shipped name or a path), resolve and validate every member.

    The member count is checked against `max_members` from the axes' sizes alone, before
    any value, member or scenario is made.

    Parameters
    ----------
    source : str or path-like
        A shipped study (``sensorless sweep --list``) or a TOML/YAML study file.
    overrides : sequence of str, optional
        ``KEY=VALUE`` settings applied to the base scenario before the axes.
    validate : bool, optional
        Check each member's physics (``simulate.prepare``) too (default True); False, e.g.
        for plotting stored results.
    max_members : int, optional
        Refuse a study of more members (default ``MAX_MEMBERS``, 1,000,000).

    Returns
    -------
    Study
        The resolved members (``points``, ``scenarios``, ``hashes``) and the study's settings.

    Raises
    ------
    ConfigError
        A bad study or member, named by axis and value (nothing has run), or too many members.
    """
    if isinstance(max_members, bool) or not isinstance(max_members, int) or max_members < 1:
        raise ConfigError("--max-members", max_members, "allowed: a whole number >= 1")
    from ..studies import REGISTRY

    path = REGISTRY.get(str(source), Path(source))
    data = _read(path)
    unknown = [k for k in data if k not in ("study", "axes", "fixed")]
    if unknown:
        raise ConfigError(unknown[0], data[unknown[0]], "unknown table; allowed: [study], [fixed], [axes]")
    head = data.get("study", {})
    if not isinstance(head, dict):
        raise ConfigError("study", head, "expected a table")
    for key in head:
        if key not in STUDY_KEYS:
            raise ConfigError(f"study.{key}", head[key], f"unknown key; allowed: {', '.join(STUDY_KEYS)}")
    base = head.get("base")
    if not isinstance(base, str) or not base:
        raise ConfigError("study.base", base, "expected a registered scenario name or a scenario file")
    if base not in scenarios.REGISTRY and not Path(base).is_absolute():
        candidate = path.parent / base
        base = str(candidate) if candidate.exists() else base
    combine = head.get("combine", "grid")
    if combine not in COMBINE:
        raise ConfigError("study.combine", combine, "allowed: 'grid' or 'zip'")
    samples, seed = head.get("samples", 0), head.get("seed", 0)
    for key, value in (("samples", samples), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigError(f"study.{key}", value, "expected a whole number >= 0")
    names = metric_names()
    keep = head.get("keep", ["rms_force_tracking_N", "max_abs_force_estimation_N",
                             "max_tip_position_error_mm"])
    if not isinstance(keep, list) or not keep or not all(isinstance(k, str) for k in keep):
        raise ConfigError("study.keep", keep, "expected a non-empty list of metric names")
    for k in keep:
        if k not in names:
            raise ConfigError("study.keep", k, f"unknown metric; known: {', '.join(names)}")
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ConfigError("study.description", description, "expected a string")
    fixed = data.get("fixed", {})
    if not isinstance(fixed, dict):
        raise ConfigError("fixed", fixed, "expected a table of dotted settings")
    raw_axes = data.get("axes")
    if not isinstance(raw_axes, dict) or not raw_axes:
        raise ConfigError("axes", raw_axes, "expected a table with at least one axis")
    axes = tuple(parse_axis(k, v) for k, v in raw_axes.items())
    check_member_count(axes, combine, samples, max_members)
    study = Study(path.stem, base, description, combine, samples, seed, tuple(keep),
                  dict(fixed), axes)
    random_axes = [a.setting for a in axes if a.random]
    if random_axes and samples == 0:
        raise ConfigError(f"axes.{random_axes[0]}", raw_axes[random_axes[0]],
                          "a random axis needs study.samples > 0")
    if samples and not random_axes:
        raise ConfigError("study.samples", samples, "needs at least one random axis "
                                                    "(uniform, normal, loguniform, integers)")

    base_scenario = scenarios.load(base, [*(f"{k}={_toml(v)}" for k, v in fixed.items()
                                            if _flat(k, v)), *overrides])
    if base_scenario.plant.engine != "builtin" and "plant.engine" not in study.axis_names:
        raise ConfigError("study.base", base, f"its plant.engine is "
                          f"'{base_scenario.plant.engine}'; a sweep runs the compiled plant "
                          "('builtin') only: run other engines one by one with 'sensorless run'")
    study._joints = {}
    for a in axes:
        if a.per_joint:
            current = _get(base_scenario, a.setting)
            if not isinstance(current, tuple):
                raise ConfigError(f"axes.{a.setting}.per_joint", True,
                                  "only for a per-joint setting (a list, one value per joint)")
            study._joints[a.setting] = len(current)
    study.points = _points(study, np.random.default_rng(seed))
    shared, pool = {}, {}
    for i, point in enumerate(study.points):
        try:
            scenario = apply_overrides(base_scenario, _member_overrides(study, point))
            if scenario.plant.engine != "builtin":  # what simulate_batch runs, checked now
                raise ConfigError("plant.engine", scenario.plant.engine,
                                  "a sweep runs the compiled plant ('builtin') only; run "
                                  "other engines one by one with 'sensorless run'")
            if validate:
                prepare(scenario, shared=shared)  # checked, then dropped: a chunk re-prepares
        except ConfigError as exc:
            raise _refused(study, i, point, exc) from None
        study.hashes.append(member_hash(scenario))
        study.scenarios.append(_intern(scenario, pool))
    return study


def _intern(scenario, pool):
    """`scenario` with every section (surface, plant, observer...) equal to one seen before
    replaced by that one, so that 10,000 members share the sections they do not vary (a
    resolved Scenario is ~3 kB of small objects, most of it in unvaried sections).
    Sections are matched by type and repr, which tells 1 from 1.0 and True from 1, so the
    shared form dumps (and hashes) exactly as the original."""
    changed = {}
    for f in dataclasses.fields(scenario):
        value = getattr(scenario, f.name)
        if dataclasses.is_dataclass(value):
            shared = pool.setdefault((type(value), repr(value)), value)
            if shared is not value:
                changed[f.name] = shared
    return dataclasses.replace(scenario, **changed) if changed else scenario


def _flat(key, value):
    if isinstance(value, dict):
        raise ConfigError(f"fixed.{key}", value, "expected dotted settings with plain values, "
                                                 "e.g. \"observer.model\" = \"nominal\"")
    return True


def _get(scenario, dotted):
    obj = scenario
    for part in dotted.split("."):
        obj = getattr(obj, part, None)
    return obj


__all__ = ["Axis", "Study", "load_study", "member_hash", "metric_columns", "metric_names"]
