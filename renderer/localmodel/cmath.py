"""Small real/complex 3-vector algebra over Dr.Jit arrays, generic over precision.

The local model is written against these helpers so that one body of code runs
in float32 (inside the renderer's kernels) and in float64 (the verification
suite and the protocol server). A real 3-vector is a tuple ``(x, y, z)`` of
Dr.Jit ``Float`` arrays; a complex number is a :class:`C`; a complex 3-vector
is a tuple of three :class:`C`.

Nothing here branches on data: every choice is a ``dr.select``, so the code
traces into a single vectorised kernel. What may differ between precisions
(tolerances scaled by the machine epsilon) is decided at trace time from the
array type (:func:`is_f64`, :func:`machine_eps`).
"""
from __future__ import annotations

import drjit as dr

# ----------------------------------------------------------------------------- lanes and precision


def is_f64(x) -> bool:
    """Whether ``x`` is a float64 array (decided at trace time, from its type)."""
    return "64" in type(x).__name__


def machine_eps(x) -> float:
    """The machine epsilon of ``x``'s precision: 2^-52 for float64, else 2^-23 (float32)."""
    return 2.0**-52 if is_f64(x) else 2.0**-23


def as_bool(flag, like):
    """A flag known statically for all lanes (a Python bool) or per lane (a Bool), as a per-lane Bool
    shaped like the Bool ``like``."""
    if flag is True:
        return like | True
    if flag is False:
        return like & False
    return flag


# ----------------------------------------------------------------------------- real vectors


def dot(a, b):
    return dr.fma(a[0], b[0], dr.fma(a[1], b[1], a[2] * b[2]))


def cross(a, b):
    return (
        dr.fma(a[1], b[2], -a[2] * b[1]),
        dr.fma(a[2], b[0], -a[0] * b[2]),
        dr.fma(a[0], b[1], -a[1] * b[0]),
    )


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def madd(a, b, s):
    """a + s * b"""
    return (dr.fma(b[0], s, a[0]), dr.fma(b[1], s, a[1]), dr.fma(b[2], s, a[2]))


def norm2(a):
    return dot(a, a)


def norm(a):
    return dr.sqrt(norm2(a))


def rsqrt(x):
    """1/sqrt(x), correctly rounded in float64: Dr.Jit's kernel rsqrt is an approximation, so a
    kernel would differ in the last bit from the same request's literals folded at trace time
    (the protocol server answers a batch with one, a lone request with the other); float32:
    dr.rsqrt."""
    return 1.0 / dr.sqrt(x) if is_f64(x) else dr.rsqrt(x)


def normalize(a):
    n2 = norm2(a)
    inv = dr.select(n2 > 0, rsqrt(dr.select(n2 > 0, n2, 1)), 0)
    return scale(a, inv)


def vselect(mask, a, b):
    return (dr.select(mask, a[0], b[0]), dr.select(mask, a[1], b[1]), dr.select(mask, a[2], b[2]))


def tensor_apply(eta, axes, v):
    """Apply the symmetric tensor ``sum_i eta_i a_i a_i^T`` to ``v`` (real)."""
    out = scale(axes[0], eta[0] * dot(axes[0], v))
    out = madd(out, axes[1], eta[1] * dot(axes[1], v))
    return madd(out, axes[2], eta[2] * dot(axes[2], v))


# ----------------------------------------------------------------------------- complex scalars


class C:
    """Complex number as a pair of Dr.Jit arrays (re, im)."""

    __slots__ = ("re", "im")

    def __init__(self, re, im=None):
        self.re = re
        self.im = 0 * re if im is None else im

    def __add__(self, o):
        if isinstance(o, C):
            return C(self.re + o.re, self.im + o.im)
        return C(self.re + o, self.im)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, C):
            return C(self.re - o.re, self.im - o.im)
        return C(self.re - o, self.im)

    def __rsub__(self, o):
        return C(o - self.re, -self.im)

    def __neg__(self):
        return C(-self.re, -self.im)

    def __mul__(self, o):
        if isinstance(o, C):
            return C(dr.fma(self.re, o.re, -self.im * o.im), dr.fma(self.re, o.im, self.im * o.re))
        return C(self.re * o, self.im * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, C):
            d = o.abs2()
            d = dr.select(d > 0, d, 1)
            return C(dr.fma(self.re, o.re, self.im * o.im) / d, dr.fma(self.im, o.re, -self.re * o.im) / d)
        return C(self.re / o, self.im / o)

    def conj(self):
        return C(self.re, -self.im)

    def abs2(self):
        return dr.fma(self.re, self.re, self.im * self.im)

    def mul_conj(self, o):
        """self * conj(o)"""
        return C(dr.fma(self.re, o.re, self.im * o.im), dr.fma(self.im, o.re, -self.re * o.im))


def cselect(mask, a: C, b: C) -> C:
    return C(dr.select(mask, a.re, b.re), dr.select(mask, a.im, b.im))


def csqrt(z: C) -> C:
    """Principal square root (branch cut on the negative real axis), without cancellation."""
    r = dr.sqrt(z.abs2())
    t = dr.sqrt(dr.maximum((r + dr.abs(z.re)) * 0.5, 0))
    safe_t = dr.select(t > 0, t, 1)
    other = dr.select(t > 0, dr.abs(z.im) / (2 * safe_t), 0)
    pos = z.re >= 0
    re = dr.select(pos, t, other)
    im = dr.select(pos, dr.select(t > 0, z.im / (2 * safe_t), 0), dr.copysign(t, z.im))
    return C(re, im)


# ----------------------------------------------------------------------------- complex vectors


def cv(a):
    """Real 3-vector as complex."""
    return (C(a[0]), C(a[1]), C(a[2]))


def cv_re(a):
    return (a[0].re, a[1].re, a[2].re)


def cv_add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def cv_scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def cv_dot(a, b):
    """Bilinear dot product (no conjugation)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cv_dot_real(a, r):
    """a . r with r real."""
    return C(dot((a[0].re, a[1].re, a[2].re), r), dot((a[0].im, a[1].im, a[2].im), r))


def cv_cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def cv_norm2(a):
    """Hermitian norm squared."""
    return a[0].abs2() + a[1].abs2() + a[2].abs2()


def cv_normalize(v):
    """v / |v| (Hermitian norm), zero for a zero vector."""
    n2 = cv_norm2(v)
    inv = dr.select(n2 > 0, rsqrt(dr.select(n2 > 0, n2, 1)), 0)
    return cv_scale(v, inv)


def cv_select(mask, a, b):
    return (cselect(mask, a[0], b[0]), cselect(mask, a[1], b[1]), cselect(mask, a[2], b[2]))


def cv_tensor_apply(eta, axes, v):
    """Real symmetric tensor applied to a complex vector."""
    re = tensor_apply(eta, axes, (v[0].re, v[1].re, v[2].re))
    im = tensor_apply(eta, axes, (v[0].im, v[1].im, v[2].im))
    return (C(re[0], im[0]), C(re[1], im[1]), C(re[2], im[2]))


def poynting(E, H):
    """Re(E x conj(H)) (twice the time-averaged Poynting vector in reduced units)."""
    Hc = (H[0].conj(), H[1].conj(), H[2].conj())
    s = cv_cross(E, Hc)
    return (s[0].re, s[1].re, s[2].re)


# ----------------------------------------------------------------------------- linear solve


def solve_complex(A, B, refine: int = 0):
    """Solve A X = B for square complex ``A`` (list of rows of :class:`C`) and RHS columns ``B``.

    Gaussian elimination with partial pivoting, unrolled; every lane solves its
    own system. ``B`` is a list of rows, each a list of right-hand-side entries.
    Returns X in the same layout as B. A vanishing pivot is replaced by a tiny
    value so that no NaN or Inf can appear (the renderer must never see one).

    ``refine``: steps of iterative refinement in working precision (residual B − A X, solved
    with the same factors). One step makes the solution componentwise backward stable (Skeel
    1980): each entry of A is then perturbed relative to itself, not to the largest entry of
    its row, which keeps small entries (fields that vanish at grazing incidence) meaningful.
    """
    n = len(A)
    U = [list(row) for row in A]
    ops = []  # the elimination, recorded to be applied to each right-hand side
    for k in range(n):
        for i in range(k + 1, n):
            swap = U[i][k].abs2() > U[k][k].abs2()
            for j in range(k, n):
                a, b = U[k][j], U[i][j]
                U[k][j], U[i][j] = cselect(swap, b, a), cselect(swap, a, b)
            ops.append((True, k, i, swap))
        piv = U[k][k]
        tiny = piv.abs2() <= 0
        piv = C(dr.select(tiny, 1e-30, piv.re), piv.im)
        U[k][k] = piv
        inv = C(1 + 0 * piv.re) / piv
        for i in range(k + 1, n):
            f = U[i][k] * inv
            for j in range(k + 1, n):
                U[i][j] = U[i][j] - f * U[k][j]
            ops.append((False, i, k, f))
    inv_diag = [C(1 + 0 * U[i][i].re) / U[i][i] for i in range(n)]
    m = len(B[0])

    def substitute(rhs):
        """The recorded row swaps and eliminations applied to ``rhs``, then back substitution."""
        R = [list(row) for row in rhs]
        for is_swap, a_row, b_row, x in ops:
            for j in range(m):
                if is_swap:  # rows a_row <-> b_row where x
                    a, b = R[a_row][j], R[b_row][j]
                    R[a_row][j], R[b_row][j] = cselect(x, b, a), cselect(x, a, b)
                else:        # row a_row -= x * row b_row
                    R[a_row][j] = R[a_row][j] - x * R[b_row][j]
        X = [[None] * m for _ in range(n)]
        for i in reversed(range(n)):
            for j in range(m):
                acc = R[i][j]
                for c in range(i + 1, n):
                    acc = acc - U[i][c] * X[c][j]
                X[i][j] = acc * inv_diag[i]
        return X

    X = substitute(B)
    for _ in range(refine):
        res = [[None] * m for _ in range(n)]
        for r in range(n):
            for c in range(m):
                acc = B[r][c]
                for j in range(n):
                    acc = acc - A[r][j] * X[j][c]
                res[r][c] = acc
        dX = substitute(res)
        X = [[X[r][c] + dX[r][c] for c in range(m)] for r in range(n)]
    return X
