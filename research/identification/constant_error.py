"""Test of section 3's hypothesis: without the abrupt change of Fig. 4, only a constant
+-10 % model error from t = 0 (paper-fig2-3 + model_error, nominal observer), is the
tracking target over 3.5-10 s met? Seeds 1000-1009. About 3 s."""
import numpy as np
from proto import run, window

from sensorless import scenarios

rows = []
for seed in range(1000, 1010):
    sc = scenarios.load("paper-fig2-3", ["model_error.relative=0.1", f"model_error.seed={seed}",
                                         "observer.model=nominal"])
    a, b = run(sc, on=False), run(sc)
    rows.append([window(a, "est", 4.5, 10.01, "mean"), window(b, "est", 4.5, 10.01, "mean"),
                 window(a, "track", 3.5, 10.01, "max"), window(b, "track", 3.5, 10.01, "max"),
                 window(b, "track", 2.5, 3.5, "max")])
rows = np.array(rows)
print("paper-fig2-3 with a constant +-10 % model error (10 seeds), median / max over seeds:")
for i, label in enumerate(("mean|lam_hat-lam| 4.5-10, package", "mean|lam_hat-lam| 4.5-10, ident",
                           "max|lam-lam_des| 3.5-10, package", "max|lam-lam_des| 3.5-10, ident",
                           "max|lam-lam_des| 2.5-3.5, ident")):
    print(f"  {label:36s} {np.median(rows[:, i]):7.3f} / {np.max(rows[:, i]):7.3f} N")
