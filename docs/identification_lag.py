"""docs/identification.md §6.3: the two lag-free data of the identification, (I-2a)
`applied` and (I-2b) `lag-corrected` (`observer.identification.disturbance_data`),
against the plain observer on every target of issue 13 that runs one scenario:

- paper-fig2-3 (exact model), max abs(lam - lam_d) per window, GPI orders 1-4 (ideal
  sensing), and RMS abs(lam - lam_d) / abs(lam_hat - lam) from 0.5 s under
  paper-realistic's sensing (the comparison table's realistic column, order 2);
- paper-fig4-identified: mean abs(lam_hat - lam) 4.5-10 s, max abs(lam - lam_d) 3.5-10 s;
- paper-realistic-identified: max 3.5-6 s, RMS 0.5-10 s; and the same without either
  friction.

    python docs/identification_lag.py            # everything (about 40 runs)
    python docs/identification_lag.py fig2-3     # one part: fig2-3, realistic-sensing,
                                                 # fig4, realistic
The Monte Carlo and the speed have their own commands (docs §7).
"""

import dataclasses
import sys

import numpy as np

from sensorless import compare, scenarios, simulate

DATA = ("applied", "lag-corrected")
FIG23_WINDOWS = ((0.0, 0.5), (0.5, 2.5), (2.5, 3.5), (3.5, 6.0), (6.0, 10.0))
FRICTIONLESS = ["plant.joint_coulomb=[0.0, 0.0, 0.0]", "plant.contact.friction_coefficient=0.0"]


def _mask(r, a, b):
    return (r.t >= a) & (r.t < b + 1e-9)


def max_tracking(r, a, b):
    return float(np.max(np.abs(r.lam - r.lam_des)[_mask(r, a, b)]))


def rms_tracking(r, a, b):
    return float(np.sqrt(np.mean(((r.lam - r.lam_des) ** 2)[_mask(r, a, b)])))


def rms_estimation(r, a, b):
    return float(np.sqrt(np.mean(((r.lam_hat - r.lam) ** 2)[_mask(r, a, b)])))


def mean_estimation(r, a=4.5, b=10.0):
    return float(np.mean(np.abs(r.lam_hat - r.lam)[_mask(r, a, b)]))


def _data(data):
    return ["observer.model=identified", f"observer.identification.disturbance_data={data}"]


def fig2_3(orders=(1, 2, 3, 4)):
    """{(order, 'plain' | data): [max abs(lam - lam_d) per FIG23_WINDOWS]}."""
    out = {}
    for k in orders:
        for label, extra in (("plain", []), *((d, _data(d)) for d in DATA)):
            r = simulate(scenarios.load("paper-fig2-3", [f"observer.order={k}", *extra]))
            out[(k, label)] = [max_tracking(r, a, b) for a, b in FIG23_WINDOWS]
    return out


def realistic_sensing():
    """{'plain' | data: (RMS tracking, RMS estimation, max tracking) from 0.5 s} on
    paper-fig2-3 with paper-realistic's sensing (as `sensorless compare` builds it)."""
    out = {}
    base = scenarios.load("paper-fig2-3")
    sensing = compare.sensing_for(base, "paper-realistic")
    for label, extra in (("plain", []), *((d, _data(d)) for d in DATA)):
        sc = dataclasses.replace(scenarios.load("paper-fig2-3", extra), sensing=sensing)
        r = simulate(sc)
        out[label] = (rms_tracking(r, 0.5, 10.0), rms_estimation(r, 0.5, 10.0),
                      max_tracking(r, 0.5, 10.0))
    return out


def fig4():
    """{data: (mean abs(lam_hat - lam) 4.5-10 s, max abs(lam - lam_d) 3.5-10 s)}."""
    out = {}
    for d in DATA:
        r = simulate(scenarios.load("paper-fig4-identified",
                                    [f"observer.identification.disturbance_data={d}"]))
        out[d] = (mean_estimation(r), max_tracking(r, 3.5, 10.0))
    return out


def realistic():
    """{(data, with frictions?): (max 3.5-6 s, RMS 0.5-10 s)} on paper-realistic-identified."""
    out = {}
    for d in DATA:
        for frictions in (True, False):
            r = simulate(scenarios.load("paper-realistic-identified",
                                        [f"observer.identification.disturbance_data={d}",
                                         *([] if frictions else FRICTIONLESS)]))
            out[(d, frictions)] = (max_tracking(r, 3.5, 6.0), rms_tracking(r, 0.5, 10.0))
    return out


def _row(cells):
    return "| " + " | ".join(cells) + " |"


def main(argv=None) -> int:
    parts = (argv if argv is not None else sys.argv[1:]) or ["fig2-3", "realistic-sensing",
                                                             "fig4", "realistic"]
    if "fig2-3" in parts:
        res = fig2_3()
        print("paper-fig2-3, max abs(lam - lam_d) per window, N (ideal sensing)")
        print(_row(["order", "data", *(f"{a:g}-{b:g} s" for a, b in FIG23_WINDOWS),
                    "worst vs plain"]))
        for (k, label), v in res.items():
            plain = res[(k, "plain")]
            worst = max(x / p - 1.0 for x, p in zip(v[1:], plain[1:]))
            print(_row([str(k), label, *(f"{x:.4f}" for x in v), f"{100 * worst:+.1f} %"]))
    if "realistic-sensing" in parts:
        print("paper-fig2-3 under paper-realistic's sensing, from 0.5 s, N: "
              "RMS tracking / RMS estimation / max tracking")
        for label, v in realistic_sensing().items():
            print(_row([label, *(f"{x:.3f}" for x in v)]))
    if "fig4" in parts:
        print("paper-fig4-identified, N: mean abs(lam_hat - lam) 4.5-10 s / max abs(lam - lam_d) 3.5-10 s")
        for d, v in fig4().items():
            print(_row([d, *(f"{x:.3f}" for x in v)]))
    if "realistic" in parts:
        print("paper-realistic-identified, N: max abs(lam - lam_d) 3.5-6 s / RMS 0.5-10 s")
        for (d, frictions), v in realistic().items():
            print(_row([d, "frictions" if frictions else "no frictions", *(f"{x:.3f}" for x in v)]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
