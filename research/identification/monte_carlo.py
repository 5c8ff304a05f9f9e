"""Monte Carlo over random +-10 % model errors (model_error.relative = 0.1, seeds 1000-1049)
on paper-fig4-nominal-observer: mean abs(lam_hat - lam) over 4.5-10 s, package loop (off)
against the prototype with identification (proto.DEFAULTS). Also paper-fig2-3's windows.
Writes docs/img/identification-monte-carlo.png. About 15 s after compilation.
Usage: python monte_carlo.py [relative first_seed count]  (other values: no figure, no fig2-3)."""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from proto import run, window

from sensorless import scenarios

HERE = os.path.dirname(os.path.abspath(__file__))
ARGS = sys.argv[1:]
RELATIVE = float(ARGS[0]) if ARGS else 0.1
SEEDS = range(int(ARGS[1]), int(ARGS[1]) + int(ARGS[2])) if ARGS else range(1000, 1050)
DEFAULT = not ARGS

off, on, trk_off, trk_on, failed = [], [], [], [], 0
for seed in SEEDS:
    sc = scenarios.load("paper-fig4-nominal-observer",
                        [f"model_error.relative={RELATIVE}", f"model_error.seed={seed}"])
    a, b = run(sc, on=False), run(sc)
    off.append(window(a, "est", 4.5, 10.01, "mean"))
    trk_off.append(window(a, "track", 3.5, 10.01, "max"))
    if not b["complete"]:
        failed += 1
        on.append(np.inf); trk_on.append(np.inf)
        continue
    on.append(window(b, "est", 4.5, 10.01, "mean"))
    trk_on.append(window(b, "track", 3.5, 10.01, "max"))
off, on = np.array(off), np.array(on)
if failed:
    print('  (diverged runs count as inf in the percentiles)')
print(f"{len(off)} model errors of +-{RELATIVE:g} (seeds {SEEDS.start}-{SEEDS.stop - 1}), {failed} diverged with identification")
for label, x in (("package loop (nominal observer)", off), ("prototype + identification", on)):
    print(f"  {label:34s} mean|lam_hat-lam| 4.5-10 s: median {np.median(x):.3f}  "
          f"95th pct {np.percentile(x, 95):.3f}  max {np.max(x):.3f} N")
print(f"  max|lam-lam_des| 3.5-10 s: off median {np.median(trk_off):.3f} 95th {np.percentile(trk_off, 95):.3f}; "
      f"ident median {np.median(trk_on):.3f} 95th {np.percentile(trk_on, 95):.3f} N")

if not DEFAULT:
    sys.exit(0)
fig, ax = plt.subplots(figsize=(6.5, 3.5))
bins = np.linspace(0, max(np.max(off[np.isfinite(off)]), 1.0), 30)
ax.hist(off, bins=bins, alpha=0.6, label="nominal observer (package loop)")
ax.hist(on[np.isfinite(on)], bins=bins, alpha=0.6, label="+ identification (prototype)")
ax.axvline(1.0, color="k", ls="--", lw=1, label="target 95th pct <= 1 N")
ax.set_xlabel("mean abs(lam_hat - lam) over 4.5-10 s [N]")
ax.set_ylabel("runs")
ax.set_title("paper-fig4, +-10 % model errors, seeds 1000-1049")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(HERE, "..", "..", "docs", "img", "identification-monte-carlo.png"), dpi=110)

# paper-fig2-3 with the option: every window against the package loop
sc = scenarios.load("paper-fig2-3")
a, b = run(sc, on=False), run(sc)
print("paper-fig2-3 windows (package loop -> with identification):")
for lo, hi in ((0.0, 0.5), (0.5, 2.5), (2.5, 3.5), (3.5, 6.0), (6.0, 10.01)):
    print(f"  {lo:4.1f}-{min(hi, 10):4.1f} s  max|lam-lam_des| {window(a, 'track', lo, hi, 'max'):7.3f} -> "
          f"{window(b, 'track', lo, hi, 'max'):7.3f}   max|lam_hat-lam| {window(a, 'est', lo, hi, 'max'):7.3f} -> "
          f"{window(b, 'est', lo, hi, 'max'):7.3f} N")
