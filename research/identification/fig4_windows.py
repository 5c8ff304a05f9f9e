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

# Which part of the +-5 % change makes the transient? The change applied to one group only.
print("paper-fig4-nominal-observer, the change restricted to one parameter group:")
sc = scenarios.load("paper-fig4-nominal-observer")
for co, label in ((range(8, 12), "gravity p9-12 only"), (range(0, 8), "inertia p1-8 only"),
                  (range(12, 15), "viscous p13-15 only")):
    for kw in (dict(on=False), dict()):
        r = run(sc, change_only=co, **kw)
        print(f"  {label:20s} {str(kw):14s}", " ".join("%.1f-%.1f: %.3f/%.3f;" % (lo, min(hi, 10), window(r, 'est', lo, hi, 'max'), window(r, 'track', lo, hi, 'max')) for lo, hi in ((2.5, 3.5), (3.5, 4.8), (4.8, 5.5), (5.5, 10.01))))
