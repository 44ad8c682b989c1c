"""Small dense linear algebra in place, for the kernels: Cholesky factorisations and solves of a
trailing block ``A[off:n, off:n]`` (the flat phase's reduced system drops its first row)."""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT


@nb.njit(**JIT)
def cholesky_factor_into(A, n, off):
    """Cholesky factor L of A[off:n, off:n] in place in its lower triangle, with the reciprocal
    1 / L_jj stored on the diagonal (the solves multiply); False if A is not positive definite."""
    return cholesky_factor_from(A, n, off, off)


@nb.njit(**JIT)
def cholesky_factor_from(A, n, off, start):
    """Finish a Cholesky factorisation of A[off:n, off:n] whose columns off..start-1 already hold the
    factor (columns start.. hold A's lower triangle); False if A is not positive definite."""
    for j in range(start, n):
        s = A[j, j]
        for k in range(off, j):
            s -= A[j, k] * A[j, k]
        if not (s > 0.0):
            return False
        inv = 1.0 / np.sqrt(s)
        A[j, j] = inv
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(off, j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s * inv
    return True


@nb.njit(**JIT)
def cholesky_solve_factored(L, b, n, off):
    """Solve (L L^T) x = b[off:n] in place in b, with L from :func:`cholesky_factor_into`."""
    for i in range(off, n):
        s = b[i]
        for k in range(off, i):
            s -= L[i, k] * b[k]
        b[i] = s * L[i, i]
    for i in range(n - 1, off - 1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= L[k, i] * b[k]
        b[i] = s * L[i, i]


@nb.njit(**JIT)
def cholesky_solve_into(A, b, n, off):
    """Solve A[off:, off:] x = b[off:] in place in b (A overwritten by its Cholesky factor); False if
    A is not positive definite."""
    if not cholesky_factor_into(A, n, off):
        return False
    cholesky_solve_factored(A, b, n, off)
    return True
