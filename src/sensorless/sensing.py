"""What the robot's encoders deliver: quantised, noisy, delayed joint angles (all optional).

    y_k = quantise(q(t_{k-d}) + w_{k-d}),  w ~ N(0, sigma^2) per joint, seeded

with d the delay in control periods and quantise(v) = step * round(v / step),
step = 2 pi / counts_per_rev. With the defaults (no noise, no quantisation, d = 0)
y_k = q(t_k) exactly. Noise comes from a counter-based generator (SplitMix64 of
(seed, k, joint)), so a run is reproducible and independent of threads and call order.

Parameter layout: params[0] = d, params[1], params[2] = high and low 32 bits of the seed
(each exact in a float64), then noise sigma (n, rad), then quantisation step (n, rad;
0 = off). State: a ring buffer of d + 1 samples, (d + 1) * n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import validate
from .errors import ConfigError, nonnegative_per_joint


@njit(cache=True)
def _splitmix64(x):
    x = (x + np.uint64(0x9E3779B97F4A7C15))
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def standard_normal(seed, k, j):
    """A standard normal number determined by (seed, k, j) alone (Box-Muller)."""
    key = _splitmix64(np.uint64(seed) * np.uint64(0x100000001B3) + np.uint64(k) * np.uint64(16)
                      + np.uint64(j))
    a = _splitmix64(key)
    b = _splitmix64(a)
    u1 = ((a >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740993.0)  # (0, 1]
    u2 = (b >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, inline="always")
def measure(params, buffer, k, q, y):
    """Push q(t_k) (with noise) into the delay buffer and write the sample y_k."""
    n = q.shape[0]
    delay = int(params[0])
    seed = (np.uint64(params[1]) << np.uint64(32)) | np.uint64(params[2])
    slot = k % (delay + 1)
    for j in range(n):
        sigma = params[3 + j]
        value = q[j]
        if sigma > 0.0:
            value += sigma * standard_normal(seed, k, j)
        buffer[slot * n + j] = value
    # the oldest sample in the ring is d periods old; before t_d the first sample repeats
    old = (k - delay) % (delay + 1) if k >= delay else 0
    for j in range(n):
        value = buffer[old * n + j]
        step = params[3 + n + j]
        if step > 0.0:
            value = step * math.floor(value / step + 0.5)
        y[j] = value


def _is_int(value):
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class SensingConfig:
    """Encoder model; defaults are ideal sensing (off).

    counts_per_rev: encoder counts per joint revolution, per joint (0 = no quantisation);
    noise_std_deg: additive Gaussian noise per joint, degrees (0 = none);
    delay_periods: measurement delay in whole control periods; seed: noise seed.
    """

    SECTION = "sensing"

    counts_per_rev: tuple = (0.0, 0.0, 0.0)  # zeros of any length: off on every joint
    noise_std_deg: tuple = (0.0, 0.0, 0.0)
    delay_periods: int = 0
    seed: int = 0

    def __post_init__(self):
        for name in ("counts_per_rev", "noise_std_deg"):
            validate.numbers_list(self, name, minimum=0.0,
                                  allowed="allowed: finite numbers >= 0 per joint (0 = off)")
        validate.integer(self, "delay_periods", minimum=0, maximum=1000,
                         allowed="allowed: a whole number of control periods from 0 to 1000")
        validate.integer(self, "seed", minimum=0, maximum=2**63 - 1,
                         allowed="allowed: an integer from 0 to 2^63 - 1")

    def build(self, n, q0):
        counts, noise_std_deg = (nonnegative_per_joint(f"sensing.{name}", getattr(self, name), n,
                                                       "0 = off")
                                 for name in ("counts_per_rev", "noise_std_deg"))
        if np.any((counts > 0) & (counts < 1)):
            raise ConfigError("sensing.counts_per_rev", list(self.counts_per_rev),
                              "allowed: 0 (off) or at least 1 count per revolution")
        if not (_is_int(self.delay_periods) and 0 <= self.delay_periods <= 1000):
            raise ConfigError("sensing.delay_periods", self.delay_periods,
                              "allowed: a whole number of control periods from 0 to 1000")
        if not (_is_int(self.seed) and 0 <= self.seed < 2**63):
            raise ConfigError("sensing.seed", self.seed, "allowed: an integer from 0 to 2^63 - 1")
        step = np.where(counts > 0, 2.0 * math.pi / np.where(counts > 0, counts, 1.0), 0.0)
        params = np.concatenate([[float(self.delay_periods), float(self.seed >> 32),
                                  float(self.seed & 0xFFFFFFFF)],
                                 np.radians(noise_std_deg), step])
        buffer = np.tile(np.asarray(q0, float), self.delay_periods + 1)
        return params, buffer
