"""Scenario registry: the paper's scenarios as data files, and loading by name or path.

    load("paper-fig4")                      # a registered scenario
    load("my_run.toml", ["controller.eta=0.05"])   # a file, with --set style overrides
"""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path

from ..configio import apply_overrides, load_scenario_file
from ..errors import ConfigError

DATA = Path(__file__).parent / "data"
REGISTRY: dict[str, Path] = {path.stem: path for path in sorted(DATA.glob("*.toml"))}

# The scenarios `sensorless reproduce` runs, in order.
PAPER = ("paper-fig2-3", "paper-fig4", "paper-fig4-nominal-observer")


def names() -> list[str]:
    """The names of the registered scenarios.

    Returns
    -------
    list of str
        ``paper-fig2-3``, ``paper-fig4``, ... in alphabetical order (``sensorless list``).
    """
    return list(REGISTRY)


def describe(name: str) -> str:
    """The one-line description of a registered scenario.

    Parameters
    ----------
    name : str
        A registered scenario name (see `names`).

    Returns
    -------
    str
        Its ``description`` setting.
    """
    return load(name).description


def load(name_or_path, overrides=()):
    """A validated Scenario from a registered name or a TOML/YAML path, with overrides.

    Parameters
    ----------
    name_or_path : str or path-like
        A registered name (``"paper-fig4"``, see `names`) or a scenario file (``.toml``, or
        ``.yaml``/``.yml`` with PyYAML).
    overrides : sequence of str, optional
        ``KEY=VALUE`` settings as ``--set`` takes them, e.g. ``["controller.eta=0.05",
        "duration=2"]``, applied in order; the description then lists them.

    Returns
    -------
    Scenario
        The scenario, every setting checked.

    Raises
    ------
    ConfigError
        An unknown name (with the closest known one), an unreadable file, or a bad
        setting (one line: field, value, what is allowed).
    """
    text = str(name_or_path)
    if not text.strip():  # Path("") is ".", the current folder
        raise ConfigError("scenario", text, f"an empty name; allowed: a scenario name "
                                            f"({', '.join(REGISTRY)}) or a .toml/.yaml path")
    try:
        exists = Path(text).exists()
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte
        exists = False
    if text in REGISTRY:
        scenario = load_scenario_file(REGISTRY[text])
    elif Path(text).suffix in (".toml", ".yaml", ".yml") or exists:
        scenario = load_scenario_file(Path(text))
    else:
        close = difflib.get_close_matches(text, list(REGISTRY), n=1, cutoff=0.5)
        hint = f"did you mean '{close[0]}'?" if close else f"known: {', '.join(REGISTRY)}"
        raise ConfigError("scenario", text, f"unknown scenario name; {hint} (or give a .toml path)")
    if not overrides:
        return scenario
    scenario = apply_overrides(scenario, overrides)
    # the saved description must not describe the defaults the overrides changed
    note = f"(overrides: {', '.join(str(o).strip() for o in overrides)})"
    description = f"{scenario.description} {note}" if scenario.description else note
    return dataclasses.replace(scenario, description=description)


__all__ = ["PAPER", "REGISTRY", "describe", "load", "names"]
