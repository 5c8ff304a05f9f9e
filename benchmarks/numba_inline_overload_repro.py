"""Reproducer of the numba (0.68.1) issue that keeps the kinds' implementations out of
numba's IR inlining (kinds.generic uses inline="never"; LLVM inlines them instead).

An @overload implementation inlined at numba IR level (inline="always") that writes an
array of a namedtuple argument loses that store when the caller passes the tuple through
`borrow.borrowed`: expected `10.0 [-5. -5. -5.  5.] [0. 1. 2. 3. 4.]`, numba 0.68.1 prints
`0.0 [-5. -5. -5.  0.] [0. 0. 0. 0. 0.]` (the store `state[n_p] = dF + x` is gone; the
optimised LLVM marks the logs' data `readnone`). Without `borrowed`, or with a plain
@njit(inline="always") function instead of the overload, it prints the expected line.

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/numba_inline_overload_repro.py
"""
import numpy as np
from collections import namedtuple
from numba import njit
from sensorless.kinds import generic, implement
from sensorless.borrow import borrowed

B = namedtuple("B", "params state work")
Args = namedtuple("Args", "ctrl logs")
Logs = namedtuple("Logs", "keep q")

def ctl(c, x, tau):
    pass
generic(ctl, inline="always")

@njit(inline="always")
def kern(params, state, work, x, tau):
    n_p = state.shape[0] - 1
    dF = state[n_p]
    for c in range(n_p):
        state[c] -= x * params[c]
    tau[0] = dF
    state[n_p] = dF + x

@implement(ctl, B)
def _ctl(c, x, tau):
    kern(c.params, c.state, c.work, x, tau)

@njit
def loop(args, s):
    args, s = borrowed((args, s))
    c = args.ctrl
    tau, = s
    acc = 0.0
    for k in range(5):
        ctl(c, 1.0, tau)
        acc += tau[0]
        if args.logs.keep:
            args.logs.q[k, 0] = tau[0]
    return acc

a = Args(B(np.ones(4), np.zeros(4), np.zeros(2)), Logs(True, np.zeros((5, 2))))
print(loop(a, (np.zeros(1),)), a.ctrl.state, a.logs.q[:, 0])
