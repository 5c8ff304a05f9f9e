"""Studies shipped with the package (`sensorless sweep --list`), as data files."""

from __future__ import annotations

from pathlib import Path

DATA = Path(__file__).parent
REGISTRY: dict[str, Path] = {path.stem: path for path in sorted(DATA.glob("*.toml"))}


def describe(name: str) -> str:
    import tomllib

    return tomllib.loads(REGISTRY[name].read_text(encoding="utf-8")).get("study", {}).get(
        "description", "")


__all__ = ["REGISTRY", "describe"]
