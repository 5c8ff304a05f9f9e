"""docs/identification.md §6.2.3: the standstill ambiguity on paper-realistic-identified.

At rest, the plant with (lam, tau_f) and one with (lam + delta, tau_f + J_phi^T delta) give
the same angles for the same torques while both friction torques are inside the box
|tau_j| <= f_c,j; W(t) is half the admissible delta range. Uses the logged truth (q, qd,
the plant's f_c): an analysis, not something an observer could compute.

    python docs/identification_standstill.py
"""

import numpy as np

from sensorless import scenarios, simulate
from sensorless.simulate import prepare


def half_range(J_phi, tau_f, f_c):
    """W: half the length of {delta : |tau_f + J_phi delta| <= f_c elementwise}."""
    lo, hi = -np.inf, np.inf
    for j in range(len(f_c)):
        if abs(J_phi[j]) < 1e-12:
            continue
        a, b = (-f_c[j] - tau_f[j]) / J_phi[j], (f_c[j] - tau_f[j]) / J_phi[j]
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return 0.5 * (hi - lo)


def main():
    sc = scenarios.load("paper-realistic-identified")
    prep = prepare(sc)
    r = simulate(sc)
    f_c = np.array(sc.plant.joint_coulomb)
    w_s = sc.plant.joint_friction_speed
    W = np.array([half_range(prep.surface.J_phi(prep.robot, q), f_c * np.tanh(qd / w_s), f_c)
                  for q, qd in zip(r.q, r.qd)])
    rest = np.max(np.abs(r.qd), axis=1) < w_s / 3  # friction well inside its box
    after = r.t >= 0.5
    print(f"at rest from {r.t[(r.t > 4.0) & rest][0]:.2f} s; "
          f"{100 * np.mean(rest[after]):.0f} % of 0.5-10 s")
    for a, b in ((3.5, 6.0), (6.0, 10.0)):
        m = (r.t >= a) & (r.t < b + 1e-9) & rest
        print(f"{a}-{b} s at rest: W median {np.median(W[m]):.2f} N, min {W[m].min():.2f} N")
    lower = np.sqrt(np.sum(np.where(rest & after, W, 0.0) ** 2) / np.sum(after))
    print(f"RMS over 0.5-10 s of W at rest: {lower:.2f} N (target 1 N)")


if __name__ == "__main__":
    main()
