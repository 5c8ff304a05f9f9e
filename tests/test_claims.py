"""README's comparison block (and docs/comparison.md's copy) against fresh measurements:
every number in it is re-measured here, so a claim cannot drift from the table."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sensorless import claims

ROOT = Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"[+−-]?\d[\d,]*(?:\.\d+)?")


def _numbers(text):
    """(the text with every number replaced by '#', the numbers as floats with decimals)."""
    found = [(m.group(), float(m.group().replace("−", "-").replace(",", "")))
             for m in NUMBER.finditer(text)]
    return NUMBER.sub("#", text), found


@pytest.fixture(scope="module")
def fresh():
    return claims.render(claims.measure())


@pytest.mark.parametrize("name", ["README.md", "docs/comparison.md"])
def test_the_generated_block_matches_fresh_measurements(name, fresh):
    written = claims.block_of((ROOT / name).read_text(encoding="utf-8"))
    shape_w, numbers_w = _numbers(written)
    shape_f, numbers_f = _numbers(fresh)
    assert shape_w == shape_f, "regenerate: python -m sensorless.claims --write README.md docs/comparison.md"
    for (text, w), (_, f) in zip(numbers_w, numbers_f):
        decimals = len(text.split(".")[1]) if "." in text else 0
        # one unit of the last printed digit, plus 0.5 %: round-off changes of the kernels
        # (other branches' work) move the noisy realistic-sensing rows by up to 0.2 % (measured)
        assert abs(w - f) <= 1.01 * 10.0 ** -decimals + 5e-3 * abs(f), (text, f)


def test_the_tuning_table_is_the_stored_presets():
    text = (ROOT / "docs/comparison.md").read_text(encoding="utf-8")
    assert claims.block_of(text, claims.TUNING_BEGIN, claims.TUNING_END) == claims.render_tuning()
