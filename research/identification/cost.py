"""Per-step cost of the identification in the prototype loop: the same compiled loop with
identification off (the package's loop replicated) and on, M = 1, 5, 20 (update every M
control steps), paper-fig4-nominal-observer, best of 7 runs each, measured in one run."""
import time

import numpy as np
from proto import run

from sensorless import scenarios

sc = scenarios.load("paper-fig4-nominal-observer")
cases = [("off", dict(on=False)), ("on, M=1", dict(M=1)), ("on, M=5", dict(M=5)), ("on, M=20", dict(M=20))]
for _, kw in cases:
    run(sc, **kw)  # compile / warm
best = {}
for _ in range(7):
    for label, kw in cases:
        best[label] = min(best.get(label, np.inf), run(sc, **kw)["loop_seconds"])
for label, _ in cases:
    print(f"{label:9s} {best[label] * 1e3:7.2f} ms loop per 10 s run ({best[label] / 10000 * 1e6:.2f} us/step), "
          f"ratio {best[label] / best['off']:.2f}")
