"""The documentation in the repository works: README is short and starts with the two
commands, its Python blocks and its own-arm scenario run as written, the scenario reference
is current and complete, and README links only inside the repository."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from sensorless import docgen, scenarios
from sensorless.config import Scenario
from sensorless.configio import to_dict

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


FIRST_COMMANDS = [
    "python3 -m venv .venv && . .venv/bin/activate && pip install . && sensorless reproduce",
    'python3 -m venv .venv && . .venv/bin/activate && pip install ".[test]" && python -m pytest -n 2',
]


def test_readme_is_short_and_starts_with_the_two_commands():
    lines = README.splitlines()
    assert len(lines) <= 250, f"README has {len(lines)} lines; keep it to a few screens"
    assert lines[:7] == ["# sensorless", "", "```sh", FIRST_COMMANDS[0], "```", "```sh",
                         FIRST_COMMANDS[1]]
    # CI runs README's test command verbatim
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert FIRST_COMMANDS[1] in ci.splitlines()


def test_readme_keeps_the_generated_claims_block():
    from sensorless import claims

    assert README.count(claims.BEGIN) == 1 and README.count(claims.END) == 1
    assert README.index(claims.BEGIN) < README.index(claims.END)


def test_readme_has_no_issue_numbers_or_history():
    assert not re.search(r"\bissue \d+|\bIssue \d+|git [0-9a-f]{7}\b", README)


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 1


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=lambda i: f"block{i + 1}")
def test_readme_python_block_runs_as_written(index, tmp_path):
    # each block on its own, in a fresh interpreter and an empty folder: a block may not
    # lean on names defined by another, and whatever it writes lands in tmp_path
    done = subprocess.run([sys.executable, "-c", BLOCKS[index]], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"README python block {index + 1} failed:\n{done.stderr[-2000:]}"


def _leaves(table, prefix=""):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}"


def test_scenario_reference_is_current():
    committed = (ROOT / "docs" / "scenario-reference.md").read_text(encoding="utf-8")
    assert committed == docgen.markdown(), \
        "docs/scenario-reference.md is stale: run 'python -m sensorless.docgen' in the repository root"


def test_scenario_reference_gives_every_setting_a_unit_and_a_range():
    text = docgen.markdown()
    rows = {m.group(1): (m.group(3), m.group(4)) for m in
            re.finditer(r"^\| `([^`]+)` \| (.*?) \| (.*?) \| (.*?) \|$", text, flags=re.M)}
    # every key a scenario file can hold (from the resolved default scenario, walked here
    # independently of docgen; optional settings that default to None added by name)
    # and of every shipped scenario (they hold [robot] and [task] tables of other kinds)
    keys = set(_leaves(to_dict(Scenario()))) | {"observer.poles", "observer.gains"}
    for name in scenarios.names():
        keys |= set(_leaves(to_dict(scenarios.load(name))))
    assert keys <= set(rows), f"undocumented: {sorted(keys - set(rows))}"
    missing = [k for k, (unit, allowed) in rows.items() if "?" in (unit, allowed)]
    assert missing == [], f"no unit or range for {missing}: add them to docgen.LEAF_FACTS " \
                          "or to the field's metadata"


def test_scenario_reference_names_each_sections_other_kinds():
    """Every `SECTION.kind` row says which kinds the section has besides its own table, as
    the registry lists them; a section nested in another ([supervisor.action]) included."""
    from sensorless.kinds import CONFIGS
    text = docgen.markdown()
    for section, kinds in CONFIGS.items():
        rows = re.findall(rf"^\| `{re.escape(section)}\.kind` \|.*\| (.*?) \|$", text, flags=re.M)
        for row in rows:
            own = re.match(r'`"([^"]+)"`', row).group(1)
            others = [k for k in kinds if k != own]
            if others:
                assert all(f"`{k}`" in row for k in others), f"{section}.kind: {row}"
            else:
                assert "(the only kind)" in row, f"{section}.kind: {row}"


def test_readme_links_stay_inside_the_repository():
    links = re.findall(r"\]\(([^)]+)\)", README)
    local = [link for link in links if not link.startswith(("http://", "https://", "#"))]
    for link in local:
        target = (ROOT / link.split("#", 1)[0]).resolve()
        assert ROOT in target.parents or target == ROOT, f"{link} points outside the repository"
        assert target.exists(), f"{link} does not exist"
    assert "docs/model.md" in links and "docs/scenario-reference.md" in links


def test_readme_own_arm_scenario_runs_as_written(tmp_path):
    # README's "bring your own arm": four sections, no gains; run as the reader would
    # (shortened to 0.3 s, long enough to pass the observer's first samples)
    pytest.importorskip("pinocchio", reason="[robot] kind = 'urdf' needs the urdf extra")
    section = README.split("## Bring your own arm", 1)[1].split("\n## ", 1)[0]
    toml = re.search(r"```toml\n(.*?)```", section, flags=re.S).group(1)
    assert [line for line in toml.splitlines() if line.startswith("[")] == \
        ["[robot]", "[surface]", "[task]", "[force]"]
    (tmp_path / "my_arm.toml").write_text(toml, encoding="utf-8")
    done = subprocess.run([sys.executable, "-m", "sensorless", "run", "my_arm.toml", "--set",
                           "duration=0.3", "--out", "my-arm", "--no-plots", "--quiet"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "my-arm" / "manifest.json").exists()
