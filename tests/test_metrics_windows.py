"""The window tables (metrics.window_table, from_streamed, format_table) of a run that ends
where a window starts: no one-sample window (a 6 s run printed `6.0-6.0`), the last sample
kept in the window that ends there, and the streamed figures equal to the logged ones."""

from __future__ import annotations

import numpy as np
import pytest

from sensorless import scenarios, simulate
from sensorless.metrics import SPEC_WINDOWS, format_table, from_streamed, window_table


@pytest.fixture(scope="module")
def six_seconds():
    return simulate(scenarios.load("paper-fig4", ["duration=6.0"]))


def test_no_one_sample_window_at_the_end(six_seconds):
    result = six_seconds
    table = window_table(result)
    assert [row["window"] for row in table] == list(SPEC_WINDOWS[:4])
    last = table[-1]
    assert last["end"] == result.t[-1]
    # 3.5 s to 6.0 s at 1 kHz, both ends included: the final sample is not lost
    assert last["samples"] == int(np.sum(result.t >= 3.5)) == 2501
    assert sum(row["samples"] for row in table) == len(result.t)
    text = format_table(result)
    assert "6.0-6.0" not in text and "3.5-6.0" in text


def test_streamed_table_keeps_the_last_sample_too(six_seconds):
    """The streamed table (the loop's windows include the last sample in every window
    reaching the end) leaves out the 6-10 s row too and equals window_table."""
    result = six_seconds
    streamed = from_streamed(result.streamed, SPEC_WINDOWS, end_time=float(result.t[-1]))
    table = window_table(result)
    assert len(streamed) == len(table) == 4
    for mine, theirs in zip(streamed, table):
        for key, value in theirs.items():
            if isinstance(value, float):
                # sums of up to 2,501 terms in another order: a few ulp relative
                assert mine[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
            else:
                assert mine[key] == value, key


def test_a_run_ending_inside_a_window_is_unchanged():
    """A 5 s run ends inside 3.5-6.0: that window is clipped to 5.0 and includes t = 5."""
    result = simulate(scenarios.load("paper-fig4", ["duration=5.0"]))
    table = window_table(result)
    assert [row["window"] for row in table] == list(SPEC_WINDOWS[:4])
    assert table[-1]["end"] == result.t[-1] and table[-1]["samples"] == 1501
