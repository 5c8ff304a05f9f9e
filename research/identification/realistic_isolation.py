"""Which realism switch of paper-realistic defeats the identification: each run with the
package loop (off), the prototype's default (controller untouched, lam_hat corrected), and
the certainty-equivalent controller (ctrl=identified). About 10 s."""
import numpy as np
from proto import run, window

from sensorless import scenarios

CASES = [("paper-realistic as is", []),
         ("no joint Coulomb", ["plant.joint_coulomb=[0,0,0]"]),
         ("no surface friction", ["plant.contact.friction_coefficient=0"]),
         ("neither friction", ["plant.contact.friction_coefficient=0", "plant.joint_coulomb=[0,0,0]"]),
         ("ideal encoders (no delay/noise/quantisation)", ["sensing.delay_periods=0", "sensing.noise_std_deg=[0,0,0]",
                                                          "sensing.counts_per_rev=[0,0,0]"])]
print("max|lam-lam_des| 3.5-6 s / RMS(lam-lam_des) 0.5-10 s / mean|lam_hat-lam| 4.5-10 s, N")
for label, ov in CASES:
    try:
        sc = scenarios.load("paper-realistic", ov)
    except Exception as exc:  # an override the loader refuses
        print(f"{label}: {exc}")
        continue
    cells = []
    for kw in (dict(on=False), dict(), dict(ctrl="identified")):
        r = run(sc, **kw)
        cells.append("diverged" if not r["complete"] else
                     f"{window(r, 'track', 3.5, 6, 'max'):6.2f} / {window(r, 'track', 0.5, 10.01, 'rms'):5.2f} / "
                     f"{window(r, 'est', 4.5, 10.01, 'mean'):5.2f}")
    print(f"{label:46s} | off {cells[0]} | ident {cells[1]} | ident+CE ctrl {cells[2]}")
