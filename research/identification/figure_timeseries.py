"""docs/img/identification-fig4.png: paper-fig4-nominal-observer and paper-realistic,
package loop (nominal observer) against the prototype with identification: lam_hat - lam,
lam - lam_des, and the identified gravity parameters against their true change."""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from proto import run

from sensorless import scenarios

HERE = os.path.dirname(os.path.abspath(__file__))
fig, ax = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
for col, name in enumerate(("paper-fig4-nominal-observer", "paper-realistic")):
    sc = scenarios.load(name)
    off, on = run(sc, on=False), run(sc)
    for r, label in ((off, "package loop (nominal observer)"), (on, "+ identification (prototype)")):
        ax[0, col].plot(r["t"], r["lam_hat"] - r["lam"], lw=0.8, label=label)
        ax[1, col].plot(r["t"], r["lam"] - r["lam_des"], lw=0.8, label=label)
    ax[0, col].set_ylim(-20, 20)
    ax[1, col].set_ylim(-20, 20)
    ax[0, col].set_title(name)
    ax[0, col].set_ylabel("lam_hat - lam [N]")
    ax[1, col].set_ylabel("lam - lam_des [N]")
    ax[0, col].legend(fontsize=7)
    rel = on["theta"][:, 8:12] / np.abs(on["p_model"][8:12])
    for i in range(4):
        ax[2, col].plot(on["t"], rel[:, i], lw=0.8, label=f"dp{9 + i} / p{9 + i}")
    true = (on["p_true"][1] - on["p_model"])[8:12] / np.abs(on["p_model"][8:12])
    for i in range(4):
        ax[2, col].axhline(true[i], color=f"C{i}", ls=":", lw=0.8)
    if col == 1:
        ax2 = ax[2, col].twinx()
        ax2.plot(on["t"], on["theta"][:, 15:18], "k", lw=0.6)
        ax2.set_ylabel("f_c identified [N m] (black; true 2, 1, 0.3)")
    ax[2, col].set_ylim(-0.3, 0.3)
    ax[2, col].set_ylabel("gravity groups, relative\n(dotted: true change)")
    ax[2, col].set_xlabel("t [s]")
    ax[2, col].legend(fontsize=7, ncol=2)
fig.tight_layout()
fig.savefig(os.path.join(HERE, "..", "..", "docs", "img", "identification-fig4.png"), dpi=90)
