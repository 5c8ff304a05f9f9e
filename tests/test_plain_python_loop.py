"""The loop as plain Python (NUMBA_DISABLE_JIT=1): the generic kernels dispatch on the
bundles' classes at each call (`kinds.generic`), so the same source runs uncompiled, as
debugging and the operation count of benchmarks/opcount.py need."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from sensorless import scenarios
from sensorless.simulate import simulate

pytestmark = pytest.mark.slow  # the loop in plain Python (NUMBA_DISABLE_JIT) in a subprocess

CHILD = """
import json
from sensorless import scenarios
from sensorless.loop import closed_loop
from sensorless.simulate import loop_arguments, prepare
args = loop_arguments(prepare(scenarios.load("paper-fig2-3", ["duration=0.02"])))
n_done, status, _ = closed_loop(args)
print(json.dumps({"n": n_done, "status": status, "q": args.logs.q.tolist(),
                  "lam_hat": args.logs.lam_hat.tolist()}))
"""


def test_the_uncompiled_loop_runs_the_same_kernels():
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    done = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    plain = json.loads(done.stdout)
    compiled = simulate(scenarios.load("paper-fig2-3", ["duration=0.02"]))
    assert plain["n"] == len(compiled.t) == 21 and plain["status"] == 0
    # the same IEEE operations in the same order (and the same libm sin/cos): equal up to
    # the last bit; 1e-12 leaves room only for a differently rounded libm call
    assert np.max(np.abs(np.array(plain["q"]) - compiled.q)) <= 1e-12
    assert np.max(np.abs(np.array(plain["lam_hat"]) - compiled.lam_hat)) <= 1e-9  # N
