"""Small dense linear algebra for the compiled kernels (n = 3: no LAPACK call overhead).

Array kernels write into outputs; the tuple kernels (`spd_inverse3`, `symmetric_matvec3`,
`cramer3`) take and return floats, so that a caller keeps everything in registers.
"""

import math

import numpy as np
from numba import njit

from .kinds import inline_into_callers


@njit(cache=True, error_model="numpy")
def cholesky_in_place(A):
    """Lower Cholesky factor of the SPD matrix A, written over A's lower triangle.

    Returns False if A is not positive definite (a non-positive pivot).
    """
    inline_into_callers()
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        r = 1.0 / d  # one division per column, multiplications below
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s * r
    return True


@njit(cache=True, error_model="numpy")
def cholesky_solve(L, b, x):
    """Solve (L L^T) x = b with L from `cholesky_in_place`; x may alias b."""
    inline_into_callers()
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s * (1.0 / L[i, i])  # the division off the chain of substitutions
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s * (1.0 / L[i, i])


@njit(cache=True, error_model="numpy")
def cholesky_solve2(L, b, x, c, y):
    """`cholesky_solve` for two right-hand sides at once: (L L^T) x = b and (L L^T) y = c
    (x may alias b, y may alias c), each with cholesky_solve's operations in its order, so
    the same numbers; one pass interleaves the two chains of divisions, which a single
    solve waits on (about 40 % less time than two solves for n = 7,
    benchmarks/spatial.py)."""
    inline_into_callers()
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        u = c[i]
        for k in range(i):
            s -= L[i, k] * x[k]
            u -= L[i, k] * y[k]
        r = 1.0 / L[i, i]  # off the chains of substitutions
        x[i] = s * r
        y[i] = u * r
    for i in range(n - 1, -1, -1):
        s = x[i]
        u = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
            u -= L[k, i] * y[k]
        r = 1.0 / L[i, i]  # off the chains of substitutions
        x[i] = s * r
        y[i] = u * r


@njit(cache=True, error_model="numpy")
def spd_inverse3(m):
    """Inverse of a symmetric positive-definite 3x3 matrix by its cofactors.

    `m` and the inverse are upper triangles (m11, m12, m13, m22, m23, m33). Returns
    (inverse, True), or (NaNs, False) if m is not positive definite (Sylvester's criterion:
    m11, the leading 2x2 minor and det(m) positive). One division, no square roots: for
    the well-conditioned inertia matrices of an arm this is as accurate as a Cholesky solve
    and has a much shorter dependency chain.
    """
    m11, m12, m13, m22, m23, m33 = m
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    c22 = m11 * m33 - m13 * m13
    c23 = m12 * m13 - m11 * m23
    c33 = m11 * m22 - m12 * m12
    det = m11 * c11 + m12 * c12 + m13 * c13
    if not (m11 > 0.0 and c33 > 0.0 and det > 0.0):
        return (np.nan, np.nan, np.nan, np.nan, np.nan, np.nan), False
    r = 1.0 / det
    return (c11 * r, c12 * r, c13 * r, c22 * r, c23 * r, c33 * r), True


@njit(cache=True, error_model="numpy")
def symmetric_matvec3(m, b):
    """M b for the symmetric 3x3 M given by its upper triangle (m11, m12, m13, m22, m23, m33)."""
    m11, m12, m13, m22, m23, m33 = m
    return (m11 * b[0] + m12 * b[1] + m13 * b[2],
            m12 * b[0] + m22 * b[1] + m23 * b[2],
            m13 * b[0] + m23 * b[1] + m33 * b[2])


@njit(cache=True, error_model="numpy")
def cramer3(A, b):
    """(x1, x2, x3, det A) with A x = b by Cramer's rule; A = (row1, row2, row3) of 3-tuples."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    b0, b1, b2 = b
    det = (a00 * (a11 * a22 - a12 * a21)
           - a01 * (a10 * a22 - a12 * a20)
           + a02 * (a10 * a21 - a11 * a20))
    x0 = (b0 * (a11 * a22 - a12 * a21)
          - a01 * (b1 * a22 - a12 * b2)
          + a02 * (b1 * a21 - a11 * b2)) / det
    x1 = (a00 * (b1 * a22 - a12 * b2)
          - b0 * (a10 * a22 - a12 * a20)
          + a02 * (a10 * b2 - b1 * a20)) / det
    x2 = (a00 * (a11 * b2 - b1 * a21)
          - a01 * (a10 * b2 - b1 * a20)
          + b0 * (a10 * a21 - a11 * a20)) / det
    return x0, x1, x2, det


@njit(cache=True, error_model="numpy")
def solve3(A, b, x):
    """Solve the general 3x3 system A x = b by Cramer's rule; returns det(A). x may alias b."""
    x[0], x[1], x[2], det = cramer3(((A[0, 0], A[0, 1], A[0, 2]),
                                     (A[1, 0], A[1, 1], A[1, 2]),
                                     (A[2, 0], A[2, 1], A[2, 2])), (b[0], b[1], b[2]))
    return det
