"""Your own scenario: a shallower surface, a constant force, encoder noise — run, check, save.

    python examples/custom_scenario.py [OUT_DIR] [--duration 3]

A scenario is data: the same settings a TOML file holds (docs/scenario-reference.md lists
every one). Here it is written as TOML text, loaded and validated like a file, changed once
more with a --set style override, run, and saved as `sensorless run` saves it, so that
`sensorless report OUT_DIR` and `sensorless export OUT_DIR` work on it.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from sensorless import scenarios, simulate
from sensorless.metrics import format_table

SCENARIO = """
name = "shallow-surface"
description = "60 degree surface, 30 N held, 0.001 deg encoder noise"
duration = 3.0

[surface]
angle_deg = 60.0

[trajectory]
phi_tool_deg = -30.0   # tool normal to a 60 degree surface: 60 - 90

[force]                 # eq. (47) with no rise and no ripple: a constant 30 N
base = 30.0
rise = 0.0
amplitude = 0.0
final = 30.0

[sensing]
noise_std_deg = [0.001, 0.001, 0.001]
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", default=None, help="output folder (default: a temporary one)")
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args(argv)

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="sensorless-custom-"))
    path = out.parent / f"{out.name}.toml"
    out.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(SCENARIO, encoding="utf-8")
    scenario = scenarios.load(path, [f"duration={args.duration}"])  # validated like any file
    result = simulate(scenario)
    print(scenario.description)
    print(format_table(result))
    after = result.t >= 0.5
    print(f"after the observer's start-up: mean lam = {np.mean(result.lam[after]):.3f} N "
          f"(desired 30 N), max abs(lam_hat - lam) = "
          f"{np.max(np.abs(result.lam_hat - result.lam)[after]):.3f} N")
    result.save(out)
    print(f"saved to {out} (try: sensorless report {out})")
    return result


if __name__ == "__main__":
    main()
