"""Identifiability of theta = (Delta p_1..15, f_c1..3) from the annihilator-projected
regressor along the paper's trajectory (docs/identification.md, section 3).

Phi_Q(t) = Q(q) [Y(q, qd, qd, qdd), tanh(qd / v_c)]    (I-6), evaluated on the reference
(q_des, qd_des, qdd_des) of paper-fig2-3 (a design quantity: no plant truth involved).
Information matrix G(t) = int_0^t S Phi_Q^T Phi_Q S dt, S = diag(|p_nominal|, 1 N m): the
parameters scaled by their size, so that singular values compare relative errors.
Prints rank / condition over time, the learnt and unlearnt SVD directions, and the
standstill bound of Coulomb friction on lam_hat. Writes docs/img/identification-information.png.
"""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sensorless import scenarios
from sensorless.robots.crs_a465 import jacobian, regressor
from sensorless.simulate import prepare

HERE = os.path.dirname(os.path.abspath(__file__))
VC = 0.02  # rad/s, the smooth sign's width (proto.DEFAULTS["vc"])
NAMES = [f"p{i}" for i in range(1, 16)] + ["fc1", "fc2", "fc3"]

prep = prepare(scenarios.load("paper-fig2-3"))
ref = prep.references
T = float(prep.scenario.control_period)
nrm = prep.surface.kernel_params()[:2]
p_nom = prep.robot.p_nominal
S = np.diag(np.concatenate([np.abs(p_nom), np.ones(3)]))
n_t = len(prep.t)
Y = np.empty((3, 15))
J = np.empty((3, 3))
G = np.zeros((18, 18))
checkpoints = [0.5, 1.0, 2.5, 3.5, 5.0, 10.0]
rows_rank = []
hist_t, hist_cond, hist_rank, hist_sv = [], [], [], []
for k in range(n_t):
    q, qd, qdd = ref.q_des[k], ref.qd_des[k], ref.qdd_des[k]
    regressor(q, qd, qd, qdd, Y)
    jacobian(q, J)
    Jp = nrm[0] * J[0] + nrm[1] * J[1]
    Q = np.eye(3) - np.outer(Jp, Jp) / (Jp @ Jp)
    Phi = np.hstack([Y, np.diag(np.tanh(qd / VC))])
    PQ = Q @ Phi @ S
    G += T * PQ.T @ PQ
    if k % 50 == 0 and k > 0:
        sv = np.linalg.svd(G, compute_uv=False)
        rank = int(np.sum(sv > 1e-9 * sv[0]))
        hist_t.append(k * T); hist_rank.append(rank); hist_sv.append(sv)
        hist_cond.append(sv[0] / sv[rank - 1])
    for c in checkpoints:
        if abs(k * T - c) < T / 2 or (c == 10.0 and k == n_t - 1):
            sv = np.linalg.svd(G, compute_uv=False)
            rank = int(np.sum(sv > 1e-9 * sv[0]))
            print(f"t = {k * T:5.2f} s: rank {rank}/18, cond (of the rank part) {sv[0] / sv[rank - 1]:.3g}, "
                  f"cond incl. 12th sv {sv[0] / sv[min(11, 17)]:.3g}")

U, sv, Vt = np.linalg.svd(G)
rank = int(np.sum(sv > 1e-9 * sv[0]))
print("\nsingular values of G(10 s) (scaled parameters, N^2 m^2 s):")
print("  " + " ".join(f"{s:.2e}" for s in sv))


def describe(v):
    order = np.argsort(-np.abs(v))
    return " ".join(f"{v[i]:+.2f}*{NAMES[i]}" for i in order if abs(v[i]) > 0.15)


print("\nlearnt directions (largest singular values; relative parameter errors):")
for i in range(6):
    print(f"  sv {sv[i]:.2e}: {describe(Vt[i])}")
print("weakest learnt and unlearnt directions:")
for i in range(rank - 3, 18):
    print(f"  sv {sv[i]:.2e}: {describe(Vt[i])}")

# What an unlearnt direction v costs the force estimate: lam_hat moves by c(t)^T Phi(t) S v
# (c^T = J_phi_x J^-T, eq. 25) while the tangent residual sees only Q Phi S v. Along the path:
print("\neffect on lam_hat of a 10 % error along each direction (max over the path, N) vs what Q sees (N m):")
effect = np.zeros(18)
seen = np.zeros(18)
for k in range(0, n_t, 10):
    q, qd, qdd = ref.q_des[k], ref.qd_des[k], ref.qdd_des[k]
    regressor(q, qd, qd, qdd, Y)
    jacobian(q, J)
    Jp = nrm[0] * J[0] + nrm[1] * J[1]
    Q = np.eye(3) - np.outer(Jp, Jp) / (Jp @ Jp)
    ck = np.linalg.solve(J, np.array([nrm[0], nrm[1], 0.0]))
    Phi = np.hstack([Y, np.diag(np.tanh(qd / VC))]) @ S
    effect = np.maximum(effect, np.abs(ck @ Phi @ (0.1 * Vt.T)))
    seen = np.maximum(seen, np.linalg.norm(Q @ Phi @ (0.1 * Vt.T), axis=0))
for i in range(18):
    print(f"  direction {i + 1:2d} (sv {sv[i]:.1e}): lam_hat {effect[i]:8.3f} N   Q-residual {seen[i]:8.4f} N m")

# Structurally unidentifiable: the null space of Q Y over ALL (q, qd, qdd) - p1 etc.? Check with
# random samples: rank of the stacked Q-projected regressor over random states and surfaces.
rng = np.random.default_rng(0)
stack = []
for _ in range(400):
    q = rng.uniform(-np.pi, np.pi, 3); qd = rng.normal(0, 1, 3); qdd = rng.normal(0, 1, 3)
    regressor(q, qd, qd, qdd, Y); jacobian(q, J)
    Jp = nrm[0] * J[0] + nrm[1] * J[1]
    Q = np.eye(3) - np.outer(Jp, Jp) / (Jp @ Jp)
    stack.append(Q @ np.hstack([Y, np.diag(np.tanh(qd / VC))]) @ S)
sv_all = np.linalg.svd(np.vstack(stack), compute_uv=False)
print(f"\nrank over random (q, qd, qdd) on the same surface: {int(np.sum(sv_all > 1e-9 * sv_all[0]))}/18 "
      "(structural rank of the projected regressor)")

# Standstill: qd = qdd = 0 at the final pose: Phi_Q has only the gravity columns and
# tanh(0) = 0, so static friction is invisible; the eq.-25 map of a joint torque into lam_hat
q_end = ref.q_des[-1]
jacobian(q_end, J)
c = np.linalg.solve(J, np.array([nrm[0], nrm[1], 0.0]))  # lam_hat = c^T w, c = J^-1 (n, 0)
f_c = np.array([2.0, 1.0, 0.3])  # paper-realistic's joint Coulomb levels
Jp = nrm[0] * J[0] + nrm[1] * J[1]
print(f"\nstandstill at the final pose: eq. (25) maps a joint torque w into lam_hat with c = J^-1 (n, 0) = "
      f"{np.round(c, 3)} (1/m); c . J_phi^T = {c @ Jp:.3f}")
print(f"  bound of static friction on lam_hat: sum |c_j| f_cj = {np.abs(c) @ f_c:.2f} N for f_c = {f_c} N m")
# the part that Q removes is attributed to the model, the rest to the contact:
P = np.outer(Jp, Jp) / (Jp @ Jp)
print(f"  of which only the J_phi^T part cannot be told from contact: max over |tau_f_j| <= f_cj of "
      f"|c . P tau_f| = {np.abs(c @ P) @ f_c:.2f} N")
# along the trajectory: when are joints slow enough that the smooth sign is not saturated?
slow = np.abs(ref.qd_des) < 3 * VC
print("  fraction of 0-10 s with some joint |qd_des| < 3 v_c (the sign undecided): "
      f"{np.mean(np.any(slow, axis=1)):.2f}; during the move 0-5 s: {np.mean(np.any(slow[prep.t < 5.0], axis=1)):.2f}")
bound_t = []
for k in range(0, n_t, 10):
    jacobian(ref.q_des[k], J)
    ck = np.linalg.solve(J, np.array([nrm[0], nrm[1], 0.0]))
    bound_t.append(np.sum(np.abs(ck) * f_c * (np.abs(ref.qd_des[k]) < 3 * VC)))
bound_t = np.array(bound_t)

fig, ax = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
ht = np.array(hist_t)
ax[0].semilogy(ht, np.array(hist_sv)[:, :18])
ax[0].set_ylabel("singular values of G(t)")
ax[0].set_title("information from the directions the contact cannot push (paper-fig2-3 path)")
ax[1].plot(ht, hist_rank, label="numerical rank (sv > 1e-9 sv_max)")
ax[1].set_ylabel("rank of G(t)")
ax[1].set_ylim(0, 19)
ax2 = ax[1].twinx()
ax2.semilogy(ht, hist_cond, "C1")
ax2.set_ylabel("condition (rank part)", color="C1")
ax[2].plot(prep.t[::10], bound_t)
ax[2].set_ylabel("static-friction bound\non lam_hat [N]")
ax[2].set_xlabel("t [s]")
fig.tight_layout()
fig.savefig(os.path.join(HERE, "..", "..", "docs", "img", "identification-information.png"), dpi=100)

# With the surface-friction column J_t^T |lam| tanh(v_t / v_t_s) (mu, the 19th parameter; |lam|
# from lam_des here): how well are joint Coulomb and surface friction told apart on this path?
VTS = 0.005
tx, ty = nrm[1], -nrm[0]
G19 = np.zeros((4, 4))  # fc1..fc3, mu only: the friction block
for k in range(n_t):
    q, qd = ref.q_des[k], ref.qd_des[k]
    jacobian(q, J)
    Jp = nrm[0] * J[0] + nrm[1] * J[1]
    Jt = tx * J[0] + ty * J[1]
    Q = np.eye(3) - np.outer(Jp, Jp) / (Jp @ Jp)
    cols = np.column_stack([np.diag(np.tanh(qd / VC)), Jt * abs(ref.lam_des[k]) * np.tanh((Jt @ qd) / VTS)])
    PQ = Q @ cols
    G19 += T * PQ.T @ PQ
sv4, V4 = np.linalg.eigh(G19)
print(f"\nfriction block (fc1, fc2, fc3, mu) of the information along the path: eigenvalues {np.round(sv4, 4)}, "
      f"condition {sv4[-1] / sv4[0]:.3g}")
print(f"  weakest direction: {np.round(V4[:, 0], 3)}  (fc1, fc2, fc3 in N m; mu)")
