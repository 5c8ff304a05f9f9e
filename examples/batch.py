"""Many runs at once: how the GPI observer's bandwidth omega0 trades force accuracy.

    python examples/batch.py [--duration 3] [--seeds 4]

`simulate_batch(..., keep="metrics")` runs every scenario in the compiled loop on parallel
threads and keeps only the per-window statistics (about 1 kB per run). Each omega0 runs
with a few random +-5 % model errors (seeded), so the table shows a spread, not one number.
"""

from __future__ import annotations

import argparse

import numpy as np

import sensorless

OMEGA0 = (25.0, 50.0, 75.0)  # rad/s; forward Euler at T = 1 ms needs omega0 T below ~0.1


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args(argv)

    variants = [sensorless.scenarios.load("paper-fig2-3", [
        f"duration={args.duration}", f"observer.omega0={w}", "observer.model=nominal",
        "model_error.relative=0.05", f"model_error.seed={seed}"])
        for w in OMEGA0 for seed in range(args.seeds)]
    metrics = sensorless.simulate_batch(variants, keep="metrics")
    window = 1  # metrics.SPEC_WINDOWS[1] = 0.5-2.5 s, after the observer's start-up
    rms_track = metrics.column("rms_force_tracking_N", window).reshape(len(OMEGA0), args.seeds)
    rms_est = metrics.column("rms_force_estimation_N", window).reshape(len(OMEGA0), args.seeds)
    print(f"{len(variants)} runs, window 0.5-2.5 s, RMS over the window "
          f"(min-max over {args.seeds} model errors):")
    print(" omega0 rad/s | RMS lam - lam_des N | RMS lam_hat - lam N")
    for i, w in enumerate(OMEGA0):
        print(f" {w:12g} | {rms_track[i].min():.3f}-{rms_track[i].max():.3f}       "
              f"| {rms_est[i].min():.3f}-{rms_est[i].max():.3f}")
    return OMEGA0, rms_track, rms_est


if __name__ == "__main__":
    main()
