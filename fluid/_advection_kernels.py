"""Numba twin of advection.koren_numpy, the Koren limiter's face values.  Same arithmetic,
one pass, no temporaries; tests/fluid/test_kernels.py pins it to the numpy version.  `koren_value` is the
one-face limiter that the fused momentum kernel (_step_kernels.py) calls too."""
import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def koren_value(up, upup, down):
    """Koren-limited face value from the upwind, second-upwind and downwind node values:
    up + 0.5 s max(0, min(2 a s, (|b| + 2 a s)/3, 2 |b|)), a = up - upup, b = down - up,
    s = sign(b) (advection.koren_numpy)."""
    a = up - upup
    b = down - up
    s = (1.0 if b > 0.0 else 0.0) - (1.0 if b < 0.0 else 0.0)  # sign(b) as two selects, no branch
    a_s = a * s
    abs_b = abs(b)
    psi_b = max(min(min(2.0 * a_s, (abs_b + 2.0 * a_s) / 3.0), 2.0 * abs_b), 0.0)
    return up + 0.5 * s * psi_b


@numba.njit(cache=True, parallel=True)
def koren_face_values(q, u_cv, axis):
    """out[m] = Koren-limited upwind value between nodes m and m+1 along `axis` (0, 1, 2).
    Layers the stencil cannot reach are left 0 (ghosts, never read back)."""
    n0, n1, n2 = q.shape
    out = np.zeros_like(q)
    s0 = 1 if axis == 0 else 0
    s1 = 1 if axis == 1 else 0
    s2 = 1 if axis == 2 else 0
    for i in numba.prange(s0, n0 - 2 * s0):
        for j in range(s1, n1 - 2 * s1):
            for k in range(s2, n2 - 2 * s2):
                q0 = q[i, j, k]
                q1 = q[i + s0, j + s1, k + s2]
                if u_cv[i, j, k] >= 0.0:
                    out[i, j, k] = koren_value(q0, q[i - s0, j - s1, k - s2], q1)
                else:
                    out[i, j, k] = koren_value(q1, q[i + 2 * s0, j + 2 * s1, k + 2 * s2], q0)
    return out
