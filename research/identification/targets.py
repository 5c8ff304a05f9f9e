"""The issue-13 targets, prototype with identification against the package's loop (off).
Usage: python targets.py [key=value ...]  (options of proto.DEFAULTS)"""
import sys

import numpy as np
from proto import run, window

from sensorless import scenarios

opts = {}
for arg in sys.argv[1:]:
    k, v = arg.split("=")
    opts[k] = v if k in ("ctrl", "recovery") else (v == "True" if v in ("True", "False") else float(v))
if "M" in opts:
    opts["M"] = int(opts["M"])


def table(name, overrides=()):
    sc = scenarios.load(name, overrides)
    off, on = run(sc, on=False), run(sc, **opts)
    rows = [("mean|lh-l| 4.5-10", "est", 4.5, 10.01, "mean"), ("bias lh-l 4.5-10", "est", 4.5, 10.01, "bias"),
            ("max|l-ld| 3.5-10", "track", 3.5, 10.01, "max"), ("max|l-ld| 3.5-6", "track", 3.5, 6.0, "max"),
            ("rms l-ld 0.5-10", "track", 0.5, 10.01, "rms")]
    print(f"{name} {' '.join(overrides)}  complete={on['complete']}")
    for label, key, a, b, st in rows:
        print(f"  {label:20s} off {window(off, key, a, b, st):8.3f}  ident {window(on, key, a, b, st):8.3f}")
    return off, on


if __name__ == "__main__":
    table("paper-fig4-nominal-observer")
    table("paper-realistic")
