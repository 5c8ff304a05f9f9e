"""paper-fig4 (observer on the true model) and paper-fig4-nominal-observer, finer windows:
where the identification adds error and where the tracking target is missed. About 5 s."""
import numpy as np
from proto import run, window
from sensorless import scenarios
for name in ("paper-fig4", "paper-fig4-nominal-observer"):
    sc = scenarios.load(name)
    for kw in (dict(on=False), dict(), dict(coulomb=False)):  # package loop, identification, no Coulomb columns
        r = run(sc, **kw)
        e = r["lam_hat"] - r["lam"]
        print(name, kw, " ".join("%.2f-%.2f: est max %.3f trk max %.3f;" % (lo, hi, window(r, 'est', lo, hi, 'max'), window(r, 'track', lo, hi, 'max')) for lo, hi in ((2.5, 3.5), (3.5, 4.8), (4.8, 5.5), (5.5, 10.01))))
