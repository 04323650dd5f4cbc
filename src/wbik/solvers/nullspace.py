"""Equality rows taken out of a QP by eliminating variables, before daqp sees it.

daqp's active-set method adds equality rows to its working set one iteration at a time, so
a humanoid's two foot contacts (12 rows) made its solve several times slower than the box
alone. The rows ``E x = f`` (m of them, independent) instead fix m coordinates in terms of
the others. With S the coordinates some row involves (a foot's rows: the floating base and
that leg) and the LU factorisation with partial pivoting ``P E_S^T = [L_1; L_2] U`` (L_1 unit
lower triangular), the pivots pick m basic coordinates B of S, the others N, and

    E x = f   <=>   x_B = x_0 + W x_N,   x_0 = L_1^-T U^-T f,   W = -L_1^-T L_2^T

(partial pivoting keeps |L| <= 1, so W stays well scaled). The QP over the free coordinates
z = (x_F, x_N), F those no row involves, has the same minimiser:

    minimise 1/2 z^T (T^T H T) z + (T^T (g + H x_0))^T z     (T: z -> x, x_0 on B)
    subject to  lb_F <= x_F <= ub_F,  lb_N <= x_N <= ub_N     (daqp's simple bounds)
                lb_B - x_0 <= W x_N <= ub_B - x_0             (m rows)
                l - C_B x_0 <= C T z <= u - C_B x_0

On TALOS with both feet in contact: 26 variables, all simply bounded, and 12 + 4 rows
instead of 38 variables and 16 rows, 12 of them equalities. The elimination is skipped
(None: the caller solves the QP as stated) when E's rows are dependent (|U|'s diagonal,
relative) or fix every coordinate they involve. The compiled kernel does the same
(``Daqp.reduced``); this is the Python path's.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgetrf as getrf, dtrtrs as trtrs

RANK_TOLERANCE = 1e-10  # |U[i, i]| below this times the largest: E's rows are dependent


def reduced_solve(solve, H, g, lb, ub, C, l, u, E, f) -> np.ndarray | None:
    """x minimising the QP (see the module) with the equality rows eliminated, solved by
    ``solve(H, g, A, upper, lower, sense)`` (daqp's call); None when the elimination does
    not apply or the reduced QP fails. C may have no rows."""
    involved = np.any(E != 0, axis=0)
    S, F = np.flatnonzero(involved), np.flatnonzero(~involved)
    m, s, nf = len(E), len(S), len(F)
    if s <= m:
        return None
    lu, swaps, info = getrf(E[:, S].T)  # LAPACK: row j swapped with row swaps[j] in turn
    diagonal = np.abs(np.diag(lu))
    if info < 0 or not diagonal.min() > RANK_TOLERANCE * diagonal.max():
        return None
    for j, pivot in enumerate(swaps):  # the pivots reorder S, the basic coordinates first
        S[j], S[pivot] = S[pivot], S[j]
    B, N, k = S[:m], S[m:], s - m
    square = lu[:m]  # U above the diagonal, L_1 (unit diagonal) below
    x0 = trtrs(square, trtrs(square, f, trans=1)[0], lower=1, trans=1, unitdiag=1)[0]
    Z = np.zeros((s, k))  # x_S = [x_0; 0] + Z x_N
    # column by column: a matrix right-hand side makes OpenBLAS wake its threads, which
    # stalled ~1 solve in 10 by milliseconds on a busy 2-core machine
    for j in range(k):
        Z[:m, j] = -trtrs(square, lu[m + j], lower=1, trans=1, unitdiag=1)[0]
    Z[m:] = np.eye(k)
    H_F = H[F]
    H_SS, H_FS = H[S][:, S], H_F[:, S]
    Hr = np.empty((nf + k, nf + k))
    Hr[:nf, :nf] = H_F[:, F]
    Hr[:nf, nf:] = H_FS @ Z
    Hr[nf:, :nf] = Hr[:nf, nf:].T
    Hr[nf:, nf:] = Z.T @ (H_SS @ Z)
    gr = np.concatenate([g[F] + H_FS[:, :m] @ x0, Z.T @ (g[S] + H_SS[:, :m] @ x0)])
    A = np.zeros((m + len(C), nf + k))
    A[:m, nf:] = Z[:m]
    A[m:, :nf] = C[:, F]
    A[m:, nf:] = C[:, S] @ Z
    Cx0 = C[:, B] @ x0
    upper = np.concatenate([ub[F], ub[N], ub[B] - x0, u - Cx0])
    lower = np.concatenate([lb[F], lb[N], lb[B] - x0, l - Cx0])
    z = solve(Hr, gr, A, upper, lower, np.zeros(len(upper), dtype=np.intc))
    if z is None:
        return None
    x = np.empty(len(g))
    x[F] = z[:nf]
    x[N] = z[nf:]
    x[B] = x0 + Z[:m] @ z[nf:]
    return x
