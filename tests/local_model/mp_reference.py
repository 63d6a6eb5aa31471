"""An independent interface solver in 40-digit arithmetic (mpmath), for checking the local model.

Formulation (Born & Wolf §15; Fedorov 1976), chosen to share nothing with
:mod:`crystalbox.renderer.localmodel` but the physics: the interface normal is +z (pointing into
the incident medium, which fills z > 0). For the common tangential wave vector k_t, the four
normal components q of each medium are all the roots of the Booker quartic
det(k k^T − |k|² I + ε) = 0 (coefficients by interpolation, roots by ``mp.polyroots``); each
wave's E is the null vector of that matrix, H = k × E (reduced units). Waves leaving the interface
on the incident side are those with normal energy flux Re(E × H*)_z > 0 (propagating) or Im q > 0
(decaying into z > 0); on the transmitted side flux < 0 or Im q < 0. Tangential E and H are
continuous: a 4×4 linear system. The reflected and transmitted powers are the total normal fluxes
of each side's superposition (cross terms included) over the incident flux.

The incident phase index is the root of det(ε − n² (I − s s^T)) = 0 (a quadratic in n²); the
fast wave takes the smaller, the slow wave the larger.
"""
from __future__ import annotations

import mpmath as mp

DIGITS = 40


def _eps(n, R):
    """ε = Σ_j n_j² a_j a_jᵀ with the principal axes a_j the rows of R (n² I when isotropic: rows
    rounded to float64 are orthonormal only to ~1e-16, which would split the double roots)."""
    if n[0] == n[1] == n[2]:
        return mp.diag([mp.mpf(n[0]) ** 2] * 3)
    return mp.matrix([[sum(mp.mpf(n[j]) ** 2 * mp.mpf(R[j][a]) * mp.mpf(R[j][b]) for j in range(3))
                       for b in range(3)] for a in range(3)])


def _M(eps, k):
    kk = k[0] ** 2 + k[1] ** 2 + k[2] ** 2
    return mp.matrix([[k[a] * k[b] - (kk if a == b else 0) + eps[a, b] for b in range(3)] for a in range(3)])


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _unit(v):
    norm = mp.sqrt(sum(abs(x) ** 2 for x in v))
    return [x / norm for x in v]


def _null_vectors(M):
    """Null vectors of M: one for a simple root; two where M has rank 1 (a double root, as in an
    isotropic medium, where every E normal to k is an eigenwave)."""
    rows = [[M[i, j] for j in range(3)] for i in range(3)]
    cands = [_cross(rows[0], rows[1]), _cross(rows[1], rows[2]), _cross(rows[2], rows[0])]
    best = max(cands, key=lambda c: sum(abs(x) ** 2 for x in c))
    scale = max(abs(M[i, j]) for i in range(3) for j in range(3))
    if mp.sqrt(sum(abs(x) ** 2 for x in best)) > mp.mpf(10) ** -15 * scale ** 2:
        return [_unit(best)]
    r = max(rows, key=lambda c: sum(abs(x) ** 2 for x in c))
    e = min(([1, 0, 0], [0, 1, 0], [0, 0, 1]), key=lambda b: abs(sum(x * y for x, y in zip(r, b))))
    E1 = _cross(r, e)
    return [_unit(E1), _unit(_cross(r, E1))]


def _roots(eps, kt):
    qs = [mp.mpf(i) for i in (-2, -1, 0, 1, 2)]
    V = mp.matrix([[q ** p for p in range(4, -1, -1)] for q in qs])
    c = mp.lu_solve(V, mp.matrix([mp.det(_M(eps, (kt[0], kt[1], q))) for q in qs]))
    return mp.polyroots([c[i] for i in range(5)], maxsteps=400, extraprec=400)


def _wave(eps, kt, q, which=0):
    k = [kt[0], kt[1], q]
    E = _null_vectors(_M(eps, k))[which]
    H = _cross(k, E)
    Sz = mp.re(_cross(E, [mp.conj(h) for h in H])[2])
    return {"q": q, "E": E, "H": H, "Sz": Sz}


def _outgoing(eps, kt, up):
    out = []
    tiny = mp.mpf(10) ** (-DIGITS // 2)
    roots = list(_roots(eps, kt))
    # a double root (isotropic media) comes out of polyroots split by ~10^(-DIGITS/2): the mean of
    # the pair is accurate to ~10^-DIGITS
    close = mp.mpf(10) ** -15
    for i in range(4):
        for j in range(i + 1, 4):
            if abs(roots[i] - roots[j]) < close:
                roots[i] = roots[j] = (roots[i] + roots[j]) / 2
    for i, r in enumerate(roots):
        which = sum(1 for z in roots[:i] if z == r)  # the second wave of a double root
        if abs(mp.im(r)) < tiny:
            w = _wave(eps, kt, mp.re(r), which)
            if (w["Sz"] > 0) == up:
                out.append(w)
        elif (mp.im(r) > 0) == up:
            w = _wave(eps, kt, r, which)
            w["Sz"] = mp.mpf(0)
            out.append(w)
    if len(out) != 2:
        raise ArithmeticError(f"expected two outgoing waves, found {len(out)}")
    return out


def solve(n_inc, R_inc, n_trn, R_trn, wave_normal, mode=None, e_inc=None):
    """Reflected and transmitted power fractions for one incident wave.

    ``n_*``: principal indices; ``R_*``: principal axes as rows; ``wave_normal``: incident unit wave
    normal (z < 0); ``mode``: +1 fast / −1 slow (anisotropic incidence) or None (isotropic incident
    medium, then ``e_inc`` gives the incident E, default the s direction y). Returns a dict with
    ``R``, ``T`` (floats), ``q_reflected`` and ``q_transmitted`` (complex).
    """
    with mp.workdps(DIGITS):
        return _solve(_eps(n_inc, R_inc), _eps(n_trn, R_trn), [mp.mpf(float(x)) for x in wave_normal],
                      mode, e_inc)


def solve_tensor(eps_inc, eps_trn, normal, wave_normal, mode):
    """:func:`solve` for anisotropic incidence on media given by their permittivity tensors (3×3,
    world frame) and an interface normal in the world frame (into the incident medium): the problem
    is turned into the frame with ``normal`` along +z in 40-digit arithmetic, so the tensors are
    taken exactly as given (no eigen-decomposition). The returned q are in that frame."""
    with mp.workdps(DIGITS):
        z = _unit([mp.mpf(float(x)) for x in normal])
        ref = [mp.mpf(1), mp.mpf(0), mp.mpf(0)] if abs(z[0]) < 0.9 else [mp.mpf(0), mp.mpf(1), mp.mpf(0)]
        x = _unit(_cross(ref, z))
        Q = mp.matrix([x, _cross(z, x), z])  # rows: the frame's axes, exactly orthonormal
        ea, eb = (Q * mp.matrix([[mp.mpf(float(v)) for v in row] for row in e]) * Q.T
                  for e in (eps_inc, eps_trn))
        s = Q * mp.matrix([mp.mpf(float(v)) for v in wave_normal])
        return _solve(ea, eb, [s[0], s[1], s[2]], mode, None)


def sheet_indices(eps, wave_normal):
    """The two phase indices (fast, slow) of a wave normal in a medium of permittivity ``eps``
    (an mp matrix, or 3×3 floats), from det(ε − n² (I − s sᵀ)) = 0, a quadratic in n²."""
    with mp.workdps(DIGITS):
        if not isinstance(eps, mp.matrix):
            eps = mp.matrix([[mp.mpf(float(v)) for v in row] for row in eps])
        s = [x if isinstance(x, mp.mpf) else mp.mpf(float(x)) for x in wave_normal]
        return _indices(eps, s)


def _indices(ea, s):
    ns = mp.sqrt(sum(x * x for x in s))
    s = [x / ns for x in s]
    P = mp.matrix([[(1 if a == b else 0) - s[a] * s[b] for b in range(3)] for a in range(3)])
    f = [mp.det(ea - x * P) for x in (0, 1, 2)]
    A2 = (f[2] - 2 * f[1] + f[0]) / 2
    A1 = f[1] - f[0] - A2
    A0 = f[0]
    disc = mp.sqrt(max(A1 * A1 - 4 * A2 * A0, 0))
    x_fast, x_slow = sorted([(-A1 + disc) / (2 * A2), (-A1 - disc) / (2 * A2)])
    return mp.sqrt(x_fast), mp.sqrt(x_slow)


def _solve(ea, eb, s, mode, e_inc):
    """The solve in the frame with the normal along +z (inside ``mp.workdps(DIGITS)``)."""
    ns = mp.sqrt(sum(x * x for x in s))
    s = [x / ns for x in s]
    n_fast, n_slow = _indices(ea, s)
    n_in = n_slow if mode == -1 else n_fast
    k_in = [n_in * c for c in s]
    kt = k_in[:2]
    if mode is None:
        E = [mp.mpf(float(c)) for c in (e_inc if e_inc is not None else (0.0, 1.0, 0.0))]
        d = sum(a * b for a, b in zip(E, s))
        E = [a - d * b for a, b in zip(E, s)]
        nE = mp.sqrt(sum(a * a for a in E))
        E = [a / nE for a in E]
        H = _cross(k_in, E)
        inc = {"E": E, "H": H, "Sz": mp.re(_cross(E, H)[2])}
    else:
        inc = _wave(ea, kt, k_in[2])
    ups, downs = _outgoing(ea, kt, True), _outgoing(eb, kt, False)
    cols = [[g * w["E"][0], g * w["E"][1], g * w["H"][0], g * w["H"][1]]
            for w, g in ((ups[0], 1), (ups[1], 1), (downs[0], -1), (downs[1], -1))]
    A = mp.matrix([[cols[c][r] for c in range(4)] for r in range(4)])
    x = mp.lu_solve(A, mp.matrix([-inc["E"][0], -inc["E"][1], -inc["H"][0], -inc["H"][1]]))
    F_in = -inc["Sz"]

    def flux(ws, amps):
        E = [sum(a * w["E"][j] for a, w in zip(amps, ws)) for j in range(3)]
        H = [sum(a * w["H"][j] for a, w in zip(amps, ws)) for j in range(3)]
        return mp.re(_cross(E, [mp.conj(h) for h in H])[2])

    def sheet(w, eps):
        """+1 (fast) or −1 (slow): the sheet whose index along the wave normal is |k|; 0 when evanescent."""
        if mp.im(w["q"]) != 0:
            return 0
        k = [kt[0], kt[1], w["q"]]
        n_f, n_s = _indices(eps, k)
        n = mp.sqrt(sum(c * c for c in k))
        return +1 if abs(n - n_f) < abs(n - n_s) else -1

    return {"R": float(flux(ups, [x[0], x[1]]) / F_in),
            "T": float(-flux(downs, [x[2], x[3]]) / F_in),
            "q_reflected": [complex(w["q"]) for w in ups],
            "q_transmitted": [complex(w["q"]) for w in downs],
            "sheets_reflected": [sheet(w, ea) for w in ups],
            "sheets_transmitted": [sheet(w, eb) for w in downs],
            # each wave's own flux (the pair's cross term vanishes for eigenwaves of distinct q)
            "powers_reflected": [float(abs(x[i]) ** 2 * ups[i]["Sz"] / F_in) for i in range(2)],
            "powers_transmitted": [float(-abs(x[2 + i]) ** 2 * downs[i]["Sz"] / F_in) for i in range(2)]}
