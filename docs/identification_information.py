"""Identifiability along the paper's path (docs/identification.md §3) and the standstill
bound (§4): prints the tables, writes docs/img/identification-information.png.

    python docs/identification_information.py

Uses only the reference path of paper-fig2-3 (q_d, qd_d, qdd_d: a design quantity, no
plant run) and sensorless.identification.information_along / normal_force_bound.
"""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from sensorless import plots, scenarios
from sensorless.identification import information_along, normal_force_bound
from sensorless.simulate import prepare

OUT = Path(__file__).parent / "img" / "identification-information.png"
V_C = 0.02  # rad/s, the estimator's default coulomb_speed
F_C = np.array([2.0, 1.0, 0.3])  # N m, paper-realistic's joint Coulomb levels
TIMES = (0.5, 1.0, 2.5, 3.5, 5.0, 10.0)


def main():
    prep = prepare(scenarios.load("paper-fig2-3"))
    robot, surface, refs = prep.robot, prep.surface, prep.references
    t = refs.t[::10]  # 10 ms: the path is smooth at that scale
    q, qd, qdd = refs.q_des[::10], refs.qd_des[::10], refs.qdd_des[::10]
    G = information_along(robot, surface, q, qd, qdd, t, coulomb_speed=V_C)
    names = [f"p{i + 1}" for i in range(robot.n_params)] + [f"f_c{j + 1}" for j in range(robot.n)]
    rank, cond = [], []
    for Gk in G:
        s = np.linalg.svd(Gk, compute_uv=False)
        r = int(np.sum(s > 1e-9 * s[0])) if s[0] > 0 else 0
        rank.append(r)
        cond.append(s[0] / s[r - 1] if r else np.nan)
    rank, cond = np.array(rank), np.array(cond)
    print("| t | " + " | ".join(f"{x:g} s" for x in TIMES) + " |")
    idx = [int(np.argmin(np.abs(t - x))) for x in TIMES]
    print("| rank of G(t) (σ > 1e-9 σ_max) | " + " | ".join(str(rank[i]) for i in idx) + " |")
    print("| condition of the rank part | " + " | ".join(f"{cond[i]:.1e}" for i in idx) + " |")
    # structural rank: random states on the surface
    rng = np.random.default_rng(0)
    acc = np.zeros_like(G[-1])
    for _ in range(400):
        k = rng.integers(len(t))
        # two samples 1 s apart: the first has weight 0 in the integral, the second 1
        acc += information_along(robot, surface, np.repeat(q[k:k + 1], 2, 0),
                                 np.repeat(rng.normal(0, 0.5, (1, robot.n)), 2, 0),
                                 np.repeat(rng.normal(0, 2.0, (1, robot.n)), 2, 0),
                                 np.array([0.0, 1.0]), coulomb_speed=V_C)[-1]
    s = np.linalg.svd(acc, compute_uv=False)
    print(f"structural rank (400 random (q on the path, qd, qdd)): {int(np.sum(s > 1e-9 * s[0]))}"
          f"/{len(s)}")
    w, V = np.linalg.eigh(G[-1])
    order = np.argsort(w)[::-1]
    print("\nG(10 s) eigenvalues and their directions (relative errors; largest entries):")
    for i in order:
        v = V[:, i]
        top = np.argsort(np.abs(v))[::-1][:3]
        print(f"  {w[i]:9.2e}: " + ", ".join(f"{v[j]:+.2f} {names[j]}" for j in top
                                             if abs(v[j]) > 0.2))
    # standstill bound (I-9) / (I-10) along the path, where some joint is slow
    bound25 = np.array([normal_force_bound(robot.jacobian(qk), surface.J_phi_x[:2], F_C)
                        for qk in q])
    bound_ls = np.array([normal_force_bound(robot.jacobian(qk), surface.J_phi_x[:2], F_C,
                                            recovery="least-squares") for qk in q])
    slow = np.any(np.abs(qd) < 3 * V_C, axis=1)
    moving = (t >= 0.0) & (t < 5.0)
    print(f"\nstandstill bound at the final pose, f_c = {F_C.tolist()} N m: eq. (25) "
          f"{bound25[-1]:.2f} N, least squares {bound_ls[-1]:.2f} N")
    print(f"some joint slower than 3 v_c: {100 * np.mean(slow):.0f} % of 0-10 s, "
          f"{100 * np.mean(slow[moving]):.0f} % of 0-5 s")

    with plots.matplotlib.rc_context(plots.STYLE):
        fig = Figure(figsize=(plots.WIDTH, 4.6), layout="constrained")
        ax = fig.subplots(3, 1, sharex=True)
        ax[0].plot(t, rank, color=plots.BLUE)
        ax[0].set_ylabel("rank G(t)")
        ax[0].set_ylim(0, len(names) + 1)
        ax[0].axhline(len(names), color="0.5", lw=0.6)
        ax[0].set_title(f"information of the projected regressor along paper-fig2-3's path "
                        f"({len(names)} parameters; line: all)", loc="left")
        ax[1].semilogy(t, cond, color=plots.ORANGE)
        ax[1].set_ylabel("condition\n(rank part)")
        ax[2].plot(t, bound25, color=plots.GREEN, label="eq. (25) recovery (I-9)")
        ax[2].plot(t, bound_ls, color=plots.VERMILLION, ls=(0, (5, 1.5)),
                   label="least-squares recovery (I-10)")
        ax[2].fill_between(t, 0, np.where(slow, bound25, np.nan), color=plots.GREEN, alpha=0.15,
                           label="some joint slower than 3 v_c")
        ax[2].set_ylabel("standstill\nbound [N]")
        ax[2].set_xlabel("t [s]")
        ax[2].legend(fontsize=plots.NOTE_SIZE, loc="upper left")
        plots.save_figure(fig, OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
