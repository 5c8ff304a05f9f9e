"""docs/identification.md §6.2.3: the standstill ambiguity on paper-realistic-identified,
and the lower bound it puts on issue 13's two realistic metrics for any estimator.

At rest, the plant with (lam, tau_f) and one with (lam + delta, tau_f + J_phi^T delta) give
the same angles for the same torques while both friction torques are inside the box
|tau_j| <= f_c,j. Two such plants A and B (delta_A, delta_B) get the same measurements,
hence the same estimates and torques, so lam_B - lam_A = delta_B - delta_A whatever the
estimator and controller do, and for either metric M (a max or an RMS of lam - lam_des,
both norms) max(M_A, M_B) >= M(delta_B - delta_A) / 2 (triangle inequality).

    per instant: delta(t) anywhere in [lo(t), hi(t)], the bound uses W(t) = (hi - lo) / 2;
    constant:    one delta for the whole rest interval (a plant whose force at rest is
                 offset by a fixed amount), delta in the intersection of those intervals.

Uses the logged truth (q, qd, the plant's f_c): an analysis, not something an observer
could compute.

    python docs/identification_standstill.py
"""

import numpy as np

from sensorless import scenarios, simulate
from sensorless.simulate import prepare


def interval(J_phi, tau_f, f_c):
    """[lo, hi] = {delta : |tau_f + J_phi delta| <= f_c elementwise}."""
    lo, hi = -np.inf, np.inf
    for j in range(len(f_c)):
        if abs(J_phi[j]) < 1e-12:
            continue
        a, b = (-f_c[j] - tau_f[j]) / J_phi[j], (f_c[j] - tau_f[j]) / J_phi[j]
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return lo, hi


def bounds(t, q, qd, J_phi_of, f_c, w_s):
    """The standstill lower bounds on max |lam - lam_des| over 3.5-6 s and on the RMS over
    0.5-10 s (per-instant and constant delta), and the facts they rest on."""
    rest = np.max(np.abs(qd), axis=1) < w_s / 3  # friction well inside its box
    lo, hi = np.array([interval(J_phi_of(qk), f_c * np.tanh(qdk / w_s), f_c)
                       for qk, qdk in zip(q, qd)]).T
    first = t[(t > 4.0) & rest][0]
    final = rest & (t >= first)  # the final rest (the arm stays at rest from `first`)
    after = t >= 0.5
    window = (t >= 3.5) & (t < 6.0 + 1e-9)
    W = 0.5 * (hi - lo)
    W_const = 0.5 * (np.min(hi[final]) - np.max(lo[final]))  # one delta over the final rest
    W_const_6 = 0.5 * (np.min(hi[final & window]) - np.max(lo[final & window]))
    return {
        "rest from": first,
        "rest share of 0.5-10 s": np.mean(rest[after]),
        "W median 5.83-6 / 6-10": (np.median(W[final & window]), np.median(W[final & (t > 6)])),
        "max 3.5-6, per instant": np.max(W[final & window]),
        "max 3.5-6, constant delta": W_const_6,
        "RMS 0.5-10, per instant": np.sqrt(np.sum(np.where(final & after, W, 0) ** 2) / np.sum(after)),
        "RMS 0.5-10, constant delta": W_const * np.sqrt(np.sum(final & after) / np.sum(after)),
    }


def main():
    sc = scenarios.load("paper-realistic-identified")
    prep = prepare(sc)
    r = simulate(sc)
    b = bounds(r.t, r.q, r.qd, lambda q: prep.surface.J_phi(prep.robot, q),
               np.array(sc.plant.joint_coulomb), sc.plant.joint_friction_speed)
    print(f"at rest from {b['rest from']:.2f} s; {100 * b['rest share of 0.5-10 s']:.0f} % of 0.5-10 s")
    print("W median 5.83-6 s / 6-10 s: %.2f / %.2f N" % b["W median 5.83-6 / 6-10"])
    for key in ("max 3.5-6, per instant", "max 3.5-6, constant delta",
                "RMS 0.5-10, per instant", "RMS 0.5-10, constant delta"):
        print(f"lower bound on {key}: {b[key]:.2f} N")


if __name__ == "__main__":
    main()
