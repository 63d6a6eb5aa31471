r"""The index surface on the line of the outgoing waves, one sheet at a time.

Every outgoing wave shares the incident wave's tangential wave vector ``k_t``, so its wave vector is
``k = k_t + q N`` (``N`` the unit normal into the incident medium, ``k`` in units of the vacuum
wavenumber). For a real wave vector the two eigenvalues of ``eta`` restricted to the plane normal to
``k`` are (Born & Wolf §15.3, with the angles to the binormals ``b_1, b_2``)

.. math:: \lambda_\pm |k|^2 = \tfrac12\left[\operatorname{tr}\eta\,|k|^2 - k\cdot\eta k
          \pm (\eta_\alpha-\eta_\gamma)\,|k\times b_1|\,|k\times b_2|\right]

and a propagating wave on sheet ``±`` satisfies ``F_±(q) = λ_±|k|^2 − 1 = 0`` ("+" is the fast wave:
larger ``λ``, smaller index). Working on each sheet on its own, instead of the Booker quartic
``det(k k^T − |k|^2 I + epsilon) = 0``, keeps full precision where the two sheets meet (optic axes,
binormals): the splitting term is a product of norms, never a difference of nearly equal numbers.

Here: the sheet function and its slope (:func:`sheet_function`), its real coefficients on the line
(:func:`sheet_line`), the exact difference quotient (:func:`sheet_quotient`) and second divided
difference (:func:`second_divided_difference`), its continuation to complex ``q``
(:func:`sheet_complex`), the point of (near-)minimal ``F`` on the line (:func:`sheet_vertex`) and the
Booker quartic's coefficients (:func:`booker_quartic`). In uniaxial media both sheets are quadratics
(the ordinary sphere and the extraordinary ellipsoid), taken in closed form. The roots themselves are
found in :mod:`.roots`.
"""
from __future__ import annotations

import drjit as dr

from . import cmath as cm
from .cmath import C
from .media import MediumArrays


def ordinary_sheet(med: MediumArrays, sigma: int):
    """Uniaxial media: Bool per lane, sheet σ is the ordinary sphere λ = η_o (η_o = eta[1] always:
    the slow sheet of a negative crystal, eta = (η_e, η_o, η_o), the fast one of a positive one)."""
    return (med.eta[1] == med.eta[2]) if sigma < 0 else (med.eta[0] == med.eta[1])


def sheet_eigenvalue(med: MediumArrays, s, sigma: int):
    """λ_σ(s) = 1/n_σ² for a unit wave normal ``s`` on sheet σ (+1 fast, −1 slow)."""
    es = med.apply_eta(s)
    g = cm.norm(cm.cross(s, med.b1)) * cm.norm(cm.cross(s, med.b2))
    lam = 0.5 * (med.trace - cm.dot(s, es) + sigma * med.split * g)
    if med.uniaxial:
        # the ordinary sheet exactly (the general formula returns η_o only to rounding, which an
        # o-wave at grazing incidence onto the same crystal would turn into a transmitted q of
        # sqrt(eps) instead of q_in)
        lam = dr.select(ordinary_sheet(med, sigma), med.eta[1], lam)
    return lam


def phase_index(med: MediumArrays, s, sigma: int):
    """Phase index n_σ of the wave with unit wave normal ``s`` on sheet σ."""
    return cm.rsqrt(sheet_eigenvalue(med, s, sigma))


def sheet_function(med, kt, N, q, sigma, kt2):
    """F_σ(q) = λ_σ|k|² − 1 and dF/dq on the line k = k_t + q N (``kt2`` = |k_t|², k_t ⊥ N)."""
    k = cm.madd(kt, N, q)
    ek = med.apply_eta(k)
    k2 = dr.fma(q, q, kt2)
    T = med.trace * k2 - cm.dot(k, ek)
    dT = 2 * med.trace * q - 2 * cm.dot(N, ek)
    if med.isotropic is True:
        return 0.5 * T - 1, 0.5 * dT
    x1 = cm.cross(k, med.b1)
    x2 = cm.cross(k, med.b2)
    g1 = cm.norm(x1)
    g2 = cm.norm(x2)
    y1 = cm.cross(N, med.b1)
    y2 = cm.cross(N, med.b2)
    dg1 = dr.select(g1 > 0, cm.dot(x1, y1) / dr.select(g1 > 0, g1, 1), 0)
    dg2 = dr.select(g2 > 0, cm.dot(x2, y2) / dr.select(g2 > 0, g2, 1), 0)
    F = 0.5 * (T + sigma * med.split * g1 * g2) - 1
    dF = 0.5 * (dT + sigma * med.split * (dg1 * g2 + g1 * dg2))
    if med.uniaxial:
        # both sheets in closed form, with fewer and smaller terms than the general expression: the
        # ordinary sphere η_o|k|² − 1 and the extraordinary ellipsoid η_e|k|² − (η_e − η_o)(k·c)² − 1
        o = ordinary_sheet(med, sigma)
        eta_e, d_eta = _extraordinary(med)
        kc = cm.dot(k, med.b1)
        Fe = dr.fma(eta_e, k2, -1) - d_eta * kc * kc
        dFe = 2 * (eta_e * q - d_eta * kc * cm.dot(N, med.b1))
        F = dr.select(o, dr.fma(med.eta[1], k2, -1), Fe)
        dF = dr.select(o, 2 * med.eta[1] * q, dFe)
    return F, dF


def _extraordinary(med):
    """Uniaxial media: (η_e, η_e − η_o) per lane (η_e = eta[0] for a negative crystal, eta[2] for a positive)."""
    neg = med.eta[1] == med.eta[2]
    eta_e = dr.select(neg, med.eta[0], med.eta[2])
    return eta_e, eta_e - med.eta[1]


def sheet_line(med, kt, N, kt2):
    """Real coefficients of sheet σ on the line: F_σ(q) = a q² + b q + c + ½σ(η_α−η_γ) sqrt(G₁(q) G₂(q)),
    with G_i(q) = |k × b_i|² = A0_i + A1_i q + A2_i q² (A0_i from the cross product itself). Shared by
    the difference quotient G, the second divided differences and the complex sheet function."""
    eN = med.apply_eta(N)
    a = 0.5 * (med.trace - cm.dot(N, eN))
    ekt = med.apply_eta(kt)
    b = -cm.dot(N, ekt)
    c = 0.5 * (med.trace * kt2 - cm.dot(kt, ekt)) - 1
    G = []
    for bn in (med.b1, med.b2):
        nb = cm.cross(N, bn)
        tb = cm.cross(kt, bn)
        G.append((cm.norm2(tb), 2 * cm.dot(tb, nb), cm.norm2(nb)))
    return a, b, c, G


def sheet_quotient(med, line, kt, N, q, q0, sigma):
    """G(q) = (F_σ(q) − F_σ(q0)) / (q − q0), in closed form without cancellation.

    With F_σ = a q² + b q + c + ½σ(η_α−η_γ) g₁g₂ − 1 on the line (g_i = |k × b_i|, whose
    squares are quadratics in q), every difference quotient factors exactly:
    (g_i²(q) − g_i²(q0)) / (q − q0) = (q + q0)|N × b_i|² + 2 (k_t × b_i)·(N × b_i), and
    g₁g₂(q) − g₁g₂(q0) = (g₁²g₂²(q) − g₁²g₂²(q0)) / (g₁g₂(q) + g₁g₂(q0)). So G is accurate to
    rounding even in float32 and even as q → q0, which makes the reflected partner of the
    incident wave as precise as the incident wave itself. ``line``: :func:`sheet_line`.
    """
    a, b, _, G_coef = line
    G = a * (q + q0) + b
    if med.isotropic is True:
        return G
    terms = []
    for bn, (_, A1, A2) in zip((med.b1, med.b2), G_coef):
        # the squares themselves from the cross products, not from the expanded quadratic: near a
        # binormal |k × b|² is tiny and the expansion would leave only its rounding (~eps |k|²),
        # whose square root (~1e-8 in float64) would then be the error of G
        gq2 = cm.norm2(cm.cross(cm.madd(kt, N, q), bn))
        g02 = cm.norm2(cm.cross(cm.madd(kt, N, q0), bn))
        terms.append((gq2, g02, (q + q0) * A2 + A1))
    (g1q, g10, d1), (g2q, g20, d2) = terms
    num = g1q * d2 + g20 * d1
    den = dr.sqrt(g1q * g2q) + dr.sqrt(g10 * g20)
    split = dr.select(den > 0, num / dr.select(den > 0, den, 1), 0)
    return G + 0.5 * sigma * med.split * split


def second_divided_difference(med, line, kt, N, x0, x1, sigma):
    """Second divided difference F_σ[x0, x0, x1] of a sheet on the line, in closed form.

    F = a q² + b q + c + h S with S = sqrt(X Y), X, Y = |k × b_i|² quadratics in q. With the Leibniz
    rule for divided differences of X Y and S[x0, x1] = P[x0, x1] / (S1 + S0) (P = X Y),
    S[x0, x0, x1] = (2 S0 P[x0, x0, x1] − P[x0, x1] P'(x0) / (S1 + S0)) / (2 S0 (S1 + S0)): nothing in it
    cancels as x1 → x0. ``line``: :func:`sheet_line`.
    """
    a, _, _, G_coef = line
    vals = []
    for bn, (_, A1, A2) in zip((med.b1, med.b2), G_coef):
        X0 = cm.norm2(cm.cross(cm.madd(kt, N, x0), bn))
        X1 = cm.norm2(cm.cross(cm.madd(kt, N, x1), bn))
        vals.append((X0, X1, A1 + A2 * (x0 + x1), A1 + 2 * A2 * x0, A2))
    (X0, X1, X01, X00, X2), (Y0, Y1, Y01, Y00, Y2) = vals
    S0 = dr.sqrt(X0 * Y0)
    S1 = dr.sqrt(X1 * Y1)
    P01 = X0 * Y01 + X01 * Y1
    P00 = X00 * Y0 + X0 * Y00
    P001 = X0 * Y2 + X00 * Y01 + X2 * Y1
    den = 2 * S0 * (S1 + S0)
    ok = den > 0
    Sdd = (2 * S0 * P001 - P01 * P00 / dr.select(ok, S1 + S0, 1)) / dr.select(ok, den, 1)
    return a + 0.5 * sigma * med.split * dr.select(ok, Sdd, 0)


def sheet_complex(med, poly, q: C, sigma: int):
    """F_σ(q) and F_σ'(q) continued to complex q (principal square root of G₁G₂)."""
    a, b, c, ((p0, p1, p2), (r0, r1, r2)) = poly
    g1 = (q * p2 + p1) * q + p0
    g2 = (q * r2 + r1) * q + r0
    d1 = q * (2 * p2) + p1
    d2 = q * (2 * r2) + r1
    prod = g1 * g2
    sq = cm.csqrt(prod)
    F = (q * a + b) * q + c + sq * (0.5 * sigma * med.split)
    dprod = d1 * g2 + g1 * d2
    dF = q * (2 * a) + b + (dprod / cm.cselect(sq.abs2() > 0, sq, C(1 + 0 * q.re))) * (0.25 * sigma * med.split)
    return F, dF


def sheet_vertex(med, kt, N, sigma, kt2, settings):
    """A point of (near-)minimal F_σ on the line: (q_v, F(q_v), curvature a_σ ≈ F''/2).

    Starts from the vertex of the average sheet's quadratic ½T − 1 and takes secant
    steps on F'. Near a binormal the sheets have a conical point where F_σ has
    a kink, which defeats derivative steps; the points of the line closest to
    each binormal are therefore candidates too, and the lowest F seen wins.
    Uniaxial sheets are quadratics: their vertex is a closed form (:func:`_vertex_uniaxial`).
    """
    if med.uniaxial:
        return _vertex_uniaxial(med, kt, N, sigma, kt2)
    eN = med.apply_eta(N)
    a = 0.5 * (med.trace - cm.dot(N, eN))
    if med.isotropic is True:
        q = 0 * a
        F, _ = sheet_function(med, kt, N, q, sigma, kt2)
        return q, F, a
    b = -cm.dot(N, med.apply_eta(kt))
    q0 = -b / (2 * a)
    F0, d0 = sheet_function(med, kt, N, q0, sigma, kt2)
    best_q, best_F = q0, F0
    q1 = q0 - d0 / (2 * a)
    curv = a
    for _ in range(settings.split_iterations):
        F1, d1 = sheet_function(med, kt, N, q1, sigma, kt2)
        better = F1 < best_F
        best_q = dr.select(better, q1, best_q)
        best_F = dr.select(better, F1, best_F)
        dq = q1 - q0
        # a secant over a step that rounding dominates says nothing: keep the last curvature
        ok = dr.abs(dq) > 1e-4 * a
        slope = dr.select(ok, (d1 - d0) / dr.select(ok, dq, 1), 2 * curv)
        good = slope > 0.25 * a
        slope = dr.select(good, slope, 2 * curv)
        curv = 0.5 * slope
        q0, d0 = q1, d1
        q1 = q1 - d1 / slope
    F1, _ = sheet_function(med, kt, N, q1, sigma, kt2)
    better = F1 < best_F
    best_q = dr.select(better, q1, best_q)
    best_F = dr.select(better, F1, best_F)
    for bn in (med.b1, med.b2):
        nb = cm.cross(N, bn)
        nb2 = cm.norm2(nb)
        ok = nb2 > 1e-12
        qc = -cm.dot(cm.cross(kt, bn), nb) / dr.select(ok, nb2, 1)
        Fc, _ = sheet_function(med, kt, N, qc, sigma, kt2)
        better = ok & (Fc < best_F)
        best_q = dr.select(better, qc, best_q)
        best_F = dr.select(better, Fc, best_F)
    return best_q, best_F, curv


def _vertex_uniaxial(med, kt, N, sigma, kt2):
    """Vertex of a uniaxial sheet on the line, in closed form: (q_v, F(q_v), a_σ).

    The ordinary sphere has its vertex at q = 0 (curvature η_o, F_v = η_o k_t² − 1); the ellipsoid
    F = A q² + B q + C with A = η_e − Δ(N·c)², B = −2Δ(k_t·c)(N·c) has its vertex at −B / 2A, where
    F_v = η_e k_t² − 1 − Δ η_e (k_t·c)² / A (Δ = η_e − η_o). Exact to rounding, and F_v from three
    terms (a secant search would take whichever point's F rounds lowest where F is flat, and the
    vertex's q is the real part of an evanescent root).
    """
    o = ordinary_sheet(med, sigma)
    eta_e, d_eta = _extraordinary(med)
    nc = cm.dot(N, med.b1)
    tc = cm.dot(kt, med.b1)
    A = eta_e - d_eta * nc * nc
    q_e = d_eta * tc * nc / A
    F_e = dr.fma(eta_e, kt2, -1) - d_eta * eta_e * tc * tc / A
    return (dr.select(o, 0, q_e), dr.select(o, dr.fma(med.eta[1], kt2, -1), F_e),
            dr.select(o, med.eta[1], A))


def booker_quartic(med, kt, N):
    """Coefficients c4..c0 of the Booker quartic det(k k^T − |k|² I + epsilon) in q.

    In the principal frame, det M = |k|² Σ ε_i k_i² − c₂|k|² + Σ (det ε / ε_i) k_i² + det ε
    with c₂ = ε₁ε₂ + ε₁ε₃ + ε₂ε₃ (from det(A + k k^T) = det A + k^T adj(A) k).
    """
    eps = [1.0 / e for e in med.eta]
    det = eps[0] * eps[1] * eps[2]
    c2 = eps[0] * eps[1] + eps[0] * eps[2] + eps[1] * eps[2]
    A0 = A1 = A2 = B0 = B1 = B2 = 0
    for i in range(3):
        ti = cm.dot(kt, med.axes[i])
        ni = cm.dot(N, med.axes[i])
        adj = det / eps[i]
        A0 = A0 + eps[i] * ti * ti
        A1 = A1 + 2 * eps[i] * ti * ni
        A2 = A2 + eps[i] * ni * ni
        B0 = B0 + adj * ti * ti
        B1 = B1 + 2 * adj * ti * ni
        B2 = B2 + adj * ni * ni
    kt2 = cm.norm2(kt)
    return (A2, A1, A0 + kt2 * A2 - c2 + B2, kt2 * A1 + B1, kt2 * A0 - c2 * kt2 + B0 + det)
