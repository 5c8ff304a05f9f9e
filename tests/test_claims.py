"""README's headline block and docs/comparison.md's full block against fresh measurements:
every number in them is re-measured here, so a claim cannot drift from the table.

Each figure is printed with a half unit of its last digit above its round-off range (ideal
sensing: three decimals, it reproduces to 3e-5 relative; realistic sensing: the range over
runs nudged in the last bit, `claims.measure`; benchmarks/claims_precision.py measures the
same across numba caches, optimisation levels, CPU targets and thread counts), so a fresh
measurement on any machine is within one unit of the last printed digit of the written one,
and a change of the model or a kernel that moves a figure by more is a failure.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sensorless import claims

pytestmark = pytest.mark.slow  # 44 runs of the paper's 6 s scenarios

ROOT = Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"[+−-]?\d[\d,]*(?:\.\d+)?")


def _numbers(text):
    """(the text with every number replaced by '#', the numbers as floats with decimals)."""
    found = [(m.group(), float(m.group().replace("−", "-").replace(",", "")))
             for m in NUMBER.finditer(text)]
    return NUMBER.sub("#", text), found


@pytest.fixture(scope="module")
def measured():
    return claims.measure()


def _unrounded(measured, full):
    """The block with every table figure to 12 decimals (the values the written ones round);
    ratios and the recovery example keep their format (compared rounded to rounded)."""
    saved = claims._f
    claims._f = lambda value, *_: f"{value:.12f}"
    try:
        return claims.render(measured, full=full)
    finally:
        claims._f = saved


def check(written, measured, full):
    shape_w, numbers_w = _numbers(written)
    shape_f, _ = _numbers(claims.render(measured, full=full))
    assert shape_w == shape_f, "regenerate: python -m sensorless.claims --write README.md docs/comparison.md"
    _, numbers_u = _numbers(_unrounded(measured, full))
    assert len(numbers_u) == len(numbers_w)
    for (text, w), (_, f) in zip(numbers_w, numbers_u):
        decimals = len(text.split(".")[1]) if "." in text else 0
        # one unit of the last printed digit: the written figure is within half a unit of
        # the value it was rounded from, and that value within half a unit of this host's
        # (the printed precision's half unit is above the round-off range); 1e-9: binary
        # round-off of the comparison itself
        assert abs(w - f) <= 10.0 ** -decimals * (1 + 1e-9), (text, f)


@pytest.mark.parametrize("name, full", [("README.md", False), ("docs/comparison.md", True)])
def test_the_generated_block_matches_fresh_measurements(name, full, measured):
    check(claims.block_of((ROOT / name).read_text(encoding="utf-8")), measured, full)


def test_the_tuning_table_is_the_stored_presets():
    text = (ROOT / "docs/comparison.md").read_text(encoding="utf-8")
    assert claims.block_of(text, claims.TUNING_BEGIN, claims.TUNING_END) == claims.render_tuning()
