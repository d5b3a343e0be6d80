"""Allocation of a designed feature rate to the joints inside their velocity box.

The controllers design a feature rate ``w`` (feature units / s) and a joint velocity ``v``
with ``J_hat v = w``. When ``v`` leaves the box ``lo <= u <= hi`` (velocity limits, and the
position band of :func:`~shapeservo.joint_limits.position_box`), scaling ``v`` down keeps its
direction but lets the most loaded joint set the pace of all of them; clipping each joint
bends the executed direction arbitrarily. The box-constrained least squares::

    u = argmin_{lo <= u <= hi} ||J_hat u - w||^2 + rho ||u - v||^2

uses every joint's headroom: it executes the feature rate closest to the designed one that
the box allows (``u = v`` whenever ``v`` is inside the box; the small ``rho``, relative to
``s_max(J_hat)^2``, picks the solution nearest ``v`` among equally good ones, e.g. in the
null space when ``p < q``). The deficit ``J_hat (u - v)`` is what the SMC's anti-windup term
integrates, so the sliding surface keeps the designed feature direction as its reference.

:func:`box_lsq` is a primal active-set method (Lawson-Hanson style, one constraint released
at a time) on the normal equations, compiled with numba; for ``q <= 12`` joints it needs a
handful of iterations and allocates nothing but its own small arrays.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["allocate", "box_lsq", "innovation", "jacobi_pinv"]

#: regularisation towards ``v`` relative to ``trace(J^T J) / q`` (dimensionless)
RHO_REL = 1e-8


@numba.njit(cache=True)
def _solve_free(H, g, free, x, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``out[free] = argmin 1/2 x^T H x - g^T x`` with ``x[~free]`` fixed (Cholesky)."""
    n = H.shape[0]
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        if free[i]:
            idx[m] = i
            m += 1
    for i in range(n):
        out[i] = x[i]
    if m == 0:
        return True
    A = np.empty((m, m))
    b = np.empty(m)
    for a in range(m):
        i = idx[a]
        r = g[i]
        for j in range(n):
            if not free[j]:
                r -= H[i, j] * x[j]
        b[a] = r
        for c in range(m):
            A[a, c] = H[i, idx[c]]
    # Cholesky in place
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, m):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(m):  # forward
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(m - 1, -1, -1):  # backward
        s = b[i]
        for k in range(i + 1, m):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]
    for a in range(m):
        out[idx[a]] = b[a]
    return True


@numba.njit(cache=True)
def box_lsq(J, w, v, lo, hi, damping=0.0):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``argmin_{lo <= u <= hi} ||J u - w||^2 + rho ||u - v||^2 + mu^2 ||u||^2`` (module doc).

    ``mu = damping * s_max(J)`` (``s_max`` bounded by the Frobenius norm): directions of
    ``J`` weaker than ``mu`` are not worth the headroom.

    Parameters: ``J`` (p, q) feature units per rad, ``w`` (p,) feature units / s, ``v`` (q,)
    rad/s (the designed velocity; also the start point, clipped), ``lo <= 0 <= hi`` (q,)
    rad/s. Returns ``(u, ok)``; ``ok`` is False when a sub-problem was not positive definite
    (then ``u`` is the last feasible iterate, still inside the box).
    """
    q = J.shape[1]
    H = J.T @ J
    tr = 0.0
    for i in range(q):
        tr += H[i, i]
    rho = RHO_REL * max(tr / q, 1e-300)
    g = J.T @ w
    mu2 = damping * damping * tr  # tr = ||J||_F^2 >= s_max^2
    for i in range(q):
        H[i, i] += rho + mu2
        g[i] += rho * v[i]
    x = np.empty(q)
    free = np.ones(q, dtype=np.bool_)
    for i in range(q):
        x[i] = min(max(v[i], lo[i]), hi[i])
        if x[i] <= lo[i] or x[i] >= hi[i]:
            free[i] = False
    z = np.empty(q)
    ok = True
    for _ in range(4 * q + 4):
        if not _solve_free(H, g, free, x, z):
            ok = False
            break
        # step from x towards z until a free variable meets its bound
        alpha = 1.0
        block = -1
        for i in range(q):
            if free[i]:
                if z[i] > hi[i] and z[i] != x[i]:
                    a = (hi[i] - x[i]) / (z[i] - x[i])
                    if a < alpha:
                        alpha, block = a, i
                elif z[i] < lo[i] and z[i] != x[i]:
                    a = (lo[i] - x[i]) / (z[i] - x[i])
                    if a < alpha:
                        alpha, block = a, i
        for i in range(q):
            if free[i]:
                x[i] = min(max(x[i] + alpha * (z[i] - x[i]), lo[i]), hi[i])
        if block >= 0:
            free[block] = False
            x[block] = hi[block] if z[block] > hi[block] else lo[block]
            continue
        # optimal on the free set: release the bound variable whose gradient points inwards
        best = 0.0
        rel = -1
        for i in range(q):
            if not free[i]:
                gi = -g[i]
                for j in range(q):
                    gi += H[i, j] * x[j]
                # at lo the objective must not decrease upwards (gi >= 0); at hi gi <= 0
                if x[i] <= lo[i] and gi < -best and hi[i] > lo[i]:
                    best, rel = -gi, i
                elif x[i] >= hi[i] and gi > best and hi[i] > lo[i]:
                    best, rel = gi, i
        if rel < 0:
            break
        free[rel] = True
    return x, ok


@numba.njit(cache=True)
def jacobi_pinv(J, rel_threshold):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Damped pseudo-inverse and condition number of ``J`` (p x q, p <= q) by one-sided Jacobi.

    The same result as :func:`shapeservo._kernels.damped_pinv_kernel` (SVD; damping
    ``mu^2 = (rel s_max)^2 - s_min^2`` only when ``s_min < rel s_max``), 2-3 times faster on
    6 x 6 matrices than LAPACK's SVD through numba (no workspace queries, no copies).
    """
    p, q = J.shape
    A = J.T.copy()  # q x p: orthogonalise its p columns, A V = U S
    V = np.eye(p)
    for _ in range(40):
        off = 0.0
        for i in range(p - 1):
            for j in range(i + 1, p):
                a = 0.0
                b = 0.0
                c = 0.0
                for k in range(q):
                    a += A[k, i] * A[k, i]
                    b += A[k, j] * A[k, j]
                    c += A[k, i] * A[k, j]
                ab = np.sqrt(a * b)
                if c == 0.0 or not ab > 0.0 or abs(c) <= 1e-15 * ab:
                    continue
                off = max(off, abs(c) / ab)
                zeta = (b - a) / (2.0 * c)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / np.sqrt(1.0 + t * t)
                sn = cs * t
                for k in range(q):
                    x = A[k, i]
                    y = A[k, j]
                    A[k, i] = cs * x - sn * y
                    A[k, j] = sn * x + cs * y
                for k in range(p):
                    x = V[k, i]
                    y = V[k, j]
                    V[k, i] = cs * x - sn * y
                    V[k, j] = sn * x + cs * y
        if off < 1e-15:
            break
    s = np.empty(p)
    for i in range(p):
        acc = 0.0
        for k in range(q):
            acc += A[k, i] * A[k, i]
        s[i] = np.sqrt(acc)
    s_max = s.max()
    s_min = s.min()
    if not s_max > 0.0:
        return np.zeros((q, p)), np.inf
    floor = rel_threshold * s_max
    mu2 = floor * floor - s_min * s_min if s_min < floor else 0.0
    # J = V diag(s) Uc^T with A = Uc diag(s): pinv = A diag(1 / (s^2 + mu2)) V^T
    out = np.zeros((q, p))
    for i in range(p):
        if s[i] > 0.0:
            f = 1.0 / (s[i] * s[i] + mu2)
            for k in range(q):
                aki = A[k, i] * f
                for m in range(p):
                    out[k, m] += aki * V[m, i]
    return out, (s_max / s_min if s_min > 0.0 else np.inf)


@numba.njit(cache=True)
def allocate(J, v, lo, hi, damping):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``(u, ok, scale)`` for the designed ``v`` (rad/s) inside ``lo <= u <= hi``: ``v``
    itself when it fits, else :func:`box_lsq` of the feature rate ``J v``; ``scale`` is the
    executed share of the designed feature rate, ``w^T J u / ||w||^2`` (1 when ``v`` fits).
    ``ok`` is False when the solver failed or gave a non-finite ``u``."""
    inside = True
    for i in range(v.size):
        if not (lo[i] <= v[i] <= hi[i]):
            inside = False
            break
    if inside:
        return v.copy(), True, 1.0
    w = J @ v
    u, ok = box_lsq(J, w, v, lo, hi, damping)
    for i in range(u.size):
        if not np.isfinite(u[i]):
            return u, False, 0.0
    ww = np.dot(w, w)
    scale = np.dot(w, J @ u) / ww if ww > 0.0 else 1.0
    return u, ok, scale


@numba.njit(cache=True)
def innovation(J, s, s_last, u_prev, dt, nu2, noise2, nu_last, nu):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``(||nu||^2, scale^2, nu . nu_last)`` of one frame, ``nu = (s - s_last) - dt J u_prev``
    written into ``nu`` (feature units): ``scale^2 = nu2 + 2 noise2 + ||dt J u_prev||^2 / 16``
    (feature units^2; see ``ControllerConfig.innovation_gate``) and the product with the last
    frame's innovation ``nu_last`` (see ``JacobianController.motion_noise2``)."""
    pred = dt * (J @ u_prev)
    n2 = 0.0
    pp = 0.0
    c1 = 0.0
    for i in range(s.size):
        x = s[i] - s_last[i] - pred[i]
        nu[i] = x
        n2 += x * x
        c1 += x * nu_last[i]
        pp += pred[i] * pred[i]
    scale2 = nu2 + 2.0 * noise2 + 0.0625 * pp
    return n2, (scale2 if scale2 > 0.0 else 1e-300), c1
