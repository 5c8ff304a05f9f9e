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
    return list(REGISTRY)


def describe(name: str) -> str:
    return load(name).description


def load(name_or_path, overrides=()):
    """A validated Scenario from a registered name or a TOML/YAML path, with overrides."""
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
