"""Scenario <-> dict <-> TOML, validated at the edge.

Every mistake raises `ConfigError` with one line naming the dotted field, the value given
and what is allowed. Types come from the dataclasses in `config`; range checks that need
physics (gains, poles, the trajectory) are made where the scenario is resolved (`simulate`).
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from pathlib import Path

from . import kinds
from .config import Scenario
from .errors import ConfigError


# Bounds on what is read (a scenario file is about 2 kB and 3 levels deep).
MAX_DOCUMENT_BYTES = 1 << 20  # a scenario file, 1 MiB
MAX_OVERRIDE_CHARS = 10_000  # one --set KEY=VALUE
MAX_DEPTH = 16  # nested tables and arrays, in a file or a --set value
from .config import MAX_NAME_CHARS, NAME_PATTERN  # noqa: E402,F401  (checked by Scenario)


def _depth(data) -> int:
    """Nesting depth of dicts/lists (iterative: no recursion however deep)."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (dict, list, tuple)):
            deepest = max(deepest, level)
            if level > MAX_DEPTH:
                return level
            stack.extend((v, level + 1) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def _check_depth(field, value, data):
    if _depth(data) > MAX_DEPTH:
        raise ConfigError(field, value, f"nested deeper than {MAX_DEPTH} levels of tables/arrays")


def _nested_type(f):
    if f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(f.default_factory):
        return f.default_factory
    return None


def from_dict(cls, data, prefix=""):
    """Build dataclass `cls` from a (nested) dict, rejecting unknown keys and wrong types."""
    if not isinstance(data, dict):
        raise ConfigError(prefix.rstrip(".") or "scenario", data, "expected a table of settings")
    if issubclass(cls, kinds.KindConfig):  # the kind's own class; others' keys are refused
        cls = kinds.config_class(cls.SECTION, data.get("kind", cls.DEFAULT_KIND))
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        plain = isinstance(key, str) and key.replace("_", "").replace("-", "").isalnum() and key.isascii()
        path = f"{prefix}{key}" if plain else f"{prefix}{key!r}"  # one printable line
        section = getattr(cls, "SECTION", None)
        owner = kinds.owner_of(section, key) if section and key not in fields else None
        if owner is not None:
            raise ConfigError(path, value, f"a setting of {section} kind '{owner}', not of "
                                           f"'{cls.KIND}'")
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f"did you mean '{prefix}{close[0]}'?" if close else \
                f"known keys: {', '.join(fields)}"
            raise ConfigError(path, value, f"unknown key; {hint}")
        f = fields[key]
        if cls is Scenario and key == "robot":
            kwargs[key] = robot_from_value(value)
            continue
        if cls is Scenario and key == "task":  # optional: a spatial robot's [task]
            from .tasks_spatial import TaskConfig
            kwargs[key] = from_dict(TaskConfig, value, "task.")
            continue
        nested = _nested_type(f)
        kwargs[key] = (from_dict(nested, value, f"{path}.") if nested is not None
                       else value)  # checked by the class's own __post_init__
    return cls(**kwargs)


def robot_from_value(value):
    """`robot = "crs-a465"` (a name), or a [robot] table with its `kind` and that kind's
    settings (e.g. kind = "planar" with the link data); a key the kind does not have is
    refused by name."""
    if isinstance(value, str):
        return value
    if not isinstance(value, dict):
        raise ConfigError("robot", value, "expected a robot name or a [robot] table with a kind")
    table = dict(value)
    kind = table.pop("kind", None)
    if kind is None:
        raise ConfigError("robot.kind", None, "missing: a [robot] table needs kind = ...")
    if kind in ("crs-a465",) and not table:
        return kind
    cls = kinds.config_class("robot", kind)
    known = set(cls.__dataclass_fields__)
    for key, item in table.items():
        if key not in known:
            raise ConfigError(f"robot.{key}", item,
                              f"not a setting of robot kind '{kind}' (its settings: "
                              f"{', '.join(sorted(known))})")
    required = [f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [name for name in required if name not in table]
    if missing:
        raise ConfigError("robot", f"kind = '{kind}'", f"missing: {', '.join(missing)}")
    return cls(**table)


def scenario_from_dict(data) -> Scenario:
    _check_depth("scenario", "(the document)", data)
    return from_dict(Scenario, data)  # the name is checked by Scenario itself


def _plain(value):
    return [_plain(v) for v in value] if isinstance(value, (tuple, list)) else value


def to_dict(obj) -> dict:
    """Dataclass -> nested dict of plain values (None fields left out: TOML has no null).

    A kind's config (one registered in `kinds.CONFIGS`) is written with its `kind` first."""
    out = {}
    kind = getattr(type(obj), "KIND", None)
    if kind is not None and not any(f.name == "kind" for f in dataclasses.fields(obj)):
        out["kind"] = kind
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_dict(value)
        elif value is not None:
            out[f.name] = _plain(value)
    return out


_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n",
                 "\f": "\\f", "\r": "\\r"}


def _toml_char(c):
    """One character of a TOML basic string: escaped if TOML forbids it raw."""
    if c in _TOML_ESCAPES:
        return _TOML_ESCAPES[c]
    if ord(c) < 0x20 or ord(c) == 0x7F:
        return f"\\u{ord(c):04x}"
    return c


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + "".join(_toml_char(c) for c in value) + '"'
    if isinstance(value, float):
        return repr(value)  # shortest repr round-trips exactly
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _dumps_table(table, name, lines):
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in table.items() if isinstance(v, dict)}
    if name:
        lines.append(f"\n[{name}]")
    lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
    for k, v in tables.items():
        _dumps_table(v, f"{name}.{k}" if name else k, lines)


def dumps_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario as TOML (every field written, so it reruns identically)."""
    lines = ["# sensorless scenario (resolved: every setting written out)"]
    _dumps_table(to_dict(scenario), "", lines)
    return "\n".join(lines) + "\n"


def load_scenario_file(path) -> Scenario:
    """Read and validate a TOML (or, with PyYAML installed, YAML) scenario file."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_DOCUMENT_BYTES + 1)
        if len(raw) > MAX_DOCUMENT_BYTES:
            raise ConfigError("scenario", str(path), f"larger than {MAX_DOCUMENT_BYTES} bytes: "
                                                      "not a scenario file")
        text = raw.decode("utf-8")  # TOML is UTF-8 whatever the locale
    except ConfigError:
        raise
    except FileNotFoundError:
        raise ConfigError("scenario", str(path), "no such file") from None
    except IsADirectoryError:
        raise ConfigError("scenario", str(path), "cannot be read: it is a directory") from None
    except UnicodeDecodeError as exc:
        raise ConfigError("scenario", str(path),
                          f"cannot be read: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError("scenario", str(path), f"cannot be read ({exc.strerror or exc.__class__.__name__})") from None
    except ValueError as exc:  # e.g. a NUL byte in the path
        raise ConfigError("scenario", str(path), f"cannot be read ({exc.__class__.__name__})") from None
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise ConfigError("scenario", str(path), "YAML needs PyYAML: pip install pyyaml") from None
        try:
            data = yaml.load(text, Loader=_yaml_loader(yaml, str(path)))
        except RecursionError:
            raise ConfigError("scenario", str(path), f"nested deeper than {MAX_DEPTH} levels") from None
        except ConfigError:
            raise
        except (ValueError, OverflowError):  # e.g. an integer of more than 4300 digits
            raise ConfigError("scenario", str(path), "a value YAML cannot convert (too many digits?)") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "unknown line"
            problem = getattr(exc, "problem", None)
            raise ConfigError("scenario", str(path),
                              f"malformed YAML at {where}" + (f": {problem}" if problem else "")) from None
    else:
        try:
            data = tomllib.loads(text)
        except RecursionError:
            raise ConfigError("scenario", str(path), f"nested deeper than {MAX_DEPTH} levels of "
                                                      "tables/arrays") from None
        except tomllib.TOMLDecodeError as exc:
            message = str(exc)
            if "(at end of document)" in message:  # say which line that is
                message = message.replace("(at end of document)",
                                          f"(at end of document, line {text.count(chr(10)) + 1})")
            raise ConfigError("scenario", str(path), f"malformed TOML: {message}") from None
        except ValueError:  # an integer of more digits than Python converts (4300)
            raise ConfigError("scenario", str(path), "a number with too many digits") from None
    return scenario_from_dict(data)


def _yaml_loader(yaml, where):
    """PyYAML's safe loader without aliases (a 384-byte alias bomb expands to gigabytes)
    and with a nesting limit (its composer recurses)."""

    class Loader(yaml.SafeLoader):
        _level = 0

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                mark = self.peek_event().start_mark
                raise ConfigError("scenario", where, f"YAML aliases (*name) are not allowed "
                                                     f"(line {mark.line + 1}); write the value out")
            self._level += 1
            try:
                if self._level > MAX_DEPTH:
                    raise ConfigError("scenario", where, f"nested deeper than {MAX_DEPTH} levels")
                return super().compose_node(parent, index)
            finally:
                self._level -= 1

    return Loader


def parse_override(text):
    """'section.key=value' -> (['section', 'key'], value), value parsed as TOML or a string."""
    if len(text) > MAX_OVERRIDE_CHARS:
        raise ConfigError("--set", text, f"longer than {MAX_OVERRIDE_CHARS} characters")
    if "=" not in text:
        raise ConfigError("--set", text, "expected KEY=VALUE, e.g. controller.eta=0.05")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError("--set", text, "expected a dotted key such as controller.eta")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word is a string: observer.model=nominal
    except RecursionError:
        value = None
    except ValueError:  # an integer of more digits than Python converts (4300)
        raise ConfigError(key, raw.strip(), "too many digits for a number") from None
    if value is None or _depth(value) > MAX_DEPTH:
        raise ConfigError(key, raw.strip(), f"nested deeper than {MAX_DEPTH} levels of tables/arrays")
    return key.split("."), value


def apply_overrides(scenario: Scenario, overrides) -> Scenario:
    """Scenario with `--set key=value` overrides applied and re-validated."""
    data = to_dict(scenario)
    given = set()
    for text in overrides:
        keys, value = parse_override(text)
        given.add(".".join(keys))
        table = data
        for i, part in enumerate(keys[:-1]):
            sub = table.get(part)
            if not isinstance(sub, dict):
                # let from_dict name the unknown or non-table key with a suggestion
                table[part] = sub if sub is not None else {}
                if not isinstance(table[part], dict):
                    raise ConfigError(".".join(keys[:i + 1]), sub, "is a value, not a section")
            table = table[part]
        table[keys[-1]] = value
    for section in kinds.CONFIGS:  # a new kind drops the old kind's settings
        table = data.get(section)
        if section != "robot" and f"{section}.kind" in given and isinstance(table, dict):
            try:
                cls = kinds.config_class(section, table.get("kind"))
            except ConfigError:
                continue  # from_dict names the bad kind
            for key in list(table):
                if key not in cls.__dataclass_fields__ and f"{section}.{key}" not in given:
                    del table[key]
    return scenario_from_dict(data)
