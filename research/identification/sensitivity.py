"""One option at a time away from proto.DEFAULTS: paper-fig4-nominal-observer (mean
abs(lam_hat - lam) 4.5-10 s, max abs(lam - lam_des) 3.5-10 s) and paper-realistic (max
3.5-6 s, RMS 0.5-10 s). Recorded to show how sensitive the figures are, NOT used to pick
the defaults. Also the identified gravity groups at 10 s on paper-fig4. About 10 s."""
import numpy as np
from proto import run, window

from sensorless import scenarios

f4 = scenarios.load("paper-fig4-nominal-observer")
re_ = scenarios.load("paper-realistic")
VARIANTS = [dict(), dict(friction_gate=0.1), dict(reset_ratio=10.0), dict(a=2.0), dict(a=20.0), dict(horizon=1.0), dict(horizon=5.0), dict(noise=0.1),
            dict(noise=2.0), dict(vc=0.01), dict(vc=0.05), dict(M=1), dict(M=10), dict(M=20),
            dict(coulomb=False), dict(gate=0.02), dict(recovery="ls"), dict(surface_friction=True),
            dict(ctrl="identified"), dict(ctrl="coulomb")]
for kw in VARIANTS:
    a, b = run(f4, **kw), run(re_, **kw)
    fa = (f"{window(a, 'est', 4.5, 10.01, 'mean'):6.3f} {window(a, 'track', 3.5, 10.01, 'max'):6.3f}"
          if a["complete"] else "diverged")
    fb = (f"{window(b, 'track', 3.5, 6, 'max'):7.2f} {window(b, 'track', 0.5, 10.01, 'rms'):6.2f}"
          if b["complete"] else "diverged")
    print(f"{str(kw or 'defaults'):32s} fig4 est/track {fa} | realistic track max/rms {fb}")
r = run(f4)
rel = r["theta"][-1, :15] / np.abs(r["p_model"])
true = (r["p_true"][1] - r["p_model"]) / np.abs(r["p_model"])
print("paper-fig4 at 10 s, identified Delta p / |p_m| (true change):")
print("  " + "  ".join(f"p{i + 1} {rel[i]:+.3f} ({true[i]:+.2f})" for i in range(15)))
