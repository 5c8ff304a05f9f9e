"""With identification off, the prototype loop must reproduce sensorless.simulate."""
import sys
import time

import numpy as np
from proto import run

import sensorless
from sensorless import scenarios

for name in ("paper-fig2-3", "paper-fig4-nominal-observer", "paper-realistic"):
    sc = scenarios.load(name)
    ref = sensorless.simulate(sc)
    t0 = time.perf_counter()
    r = run(sc, on=False)
    dt = time.perf_counter() - t0
    print(f"{name}: max|lam diff| {np.max(np.abs(r['lam'] - ref.lam)):.2e} N, "
          f"max|lam_hat diff| {np.max(np.abs(r['lam_hat'] - ref.lam_hat)):.2e} N, "
          f"max|q diff| {np.max(np.abs(r['q'] - ref.q)):.2e} rad  ({dt:.2f} s)")
