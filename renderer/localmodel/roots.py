"""The normal components ``q`` of the outgoing waves: the roots of each sheet on one side.

Real roots (propagating waves) are found by safeguarded Newton iteration inside a bracket, and each is
assigned to the reflected or the transmitted side by the sign of the normal energy flux (``dF/dq``),
not by the sign of ``q`` (in an anisotropic medium a reflected wave normal may point towards the
interface). The reflected partner of the incident wave, on the incident wave's own sheet, is the root
of the exact difference quotient (:func:`.surface.sheet_quotient`), so it is as precise as the
incident wave itself.

Evanescent waves (``F_± > 0`` on the whole line: total internal reflection, or one sheet cut off) have
complex ``q``; they are found by complex Newton iteration on the Booker quartic from the quadratic
model of the sheet, with deflation by the other sheet's real roots, taking the root that decays away
from the interface (float64: then polished on the sheet function itself). In uniaxial media every root
is a closed form from the sheets' vertices.
"""
from __future__ import annotations

import drjit as dr

from . import cmath as cm
from .cmath import C
from .surface import (booker_quartic, ordinary_sheet, sheet_complex, sheet_function, sheet_line,
                      sheet_quotient, sheet_vertex)


def _quartic_value(coef, q: C) -> C:
    c4, c3, c2, c1, c0 = coef
    return (((q * c4 + c3) * q + c2) * q + c1) * q + c0


def _complex_newton_quartic(coef, q: C, iterations: int) -> C:
    c4, c3, c2, c1, c0 = coef
    for _ in range(iterations):
        p = (((q * c4 + c3) * q + c2) * q + c1) * q + c0
        dp = ((q * (4 * c4) + 3 * c3) * q + 2 * c2) * q + c1
        ok = dp.abs2() > 0
        step = p / dp
        q = cm.cselect(ok, q - step, q)
    return q


def _polish_evanescent(med, poly, q: C, side, iterations=2):
    """Newton steps for an evanescent root on the sheet function itself (not the Booker quartic, whose
    evaluation near a close pair q_v ± iκ cancels ~100x more: its biaxial roots are ~200 ulp off).
    The root lies on whichever branch vanishes there; a step is kept only if it lowers |F| and keeps
    the root decaying to its side."""
    Fp, _ = sheet_complex(med, poly, q, +1)
    Fm, _ = sheet_complex(med, poly, q, -1)
    plus = Fp.abs2() <= Fm.abs2()
    for _ in range(iterations):
        Fp, dFp = sheet_complex(med, poly, q, +1)
        Fm, dFm = sheet_complex(med, poly, q, -1)
        F = cm.cselect(plus, Fp, Fm)
        dF = cm.cselect(plus, dFp, dFm)
        step = F / dF
        qn = q - step
        Fnp, _ = sheet_complex(med, poly, qn, +1)
        Fnm, _ = sheet_complex(med, poly, qn, -1)
        Fn = cm.cselect(plus, Fnp, Fnm)
        ok = (dF.abs2() > 0) & (Fn.abs2() < F.abs2()) & (qn.im * side > 0) & (
            step.abs2() < 1e-12 * (1 + q.abs2()))
        q = cm.cselect(ok, qn, q)
    return q


def _real_root(med, kt, N, sigma, side, kt2, settings, vertex, known=None, known_mask=None):
    """Real root q of sheet σ on one side (+1: flux along +N, reflected; −1: along −N, transmitted).

    ``known``: the incident wave's q where this is the incident wave's own sheet
    (``known_mask`` per lane, or all lanes when None): the sheet then certainly
    propagates on the reflected side too, and the reflected root starts from the
    mirror image 2 q_v − q_in (exact for quadratic sheets).
    Returns (q, propagating Bool).
    """
    q_v, F_v, curv = vertex
    propagating = F_v < 0
    q = q_v + side * dr.sqrt(dr.maximum(-F_v / curv, 0))
    # the index surface lies inside the sphere |k| <= n_gamma: |q| <= sqrt(n_gamma^2 - |k_t|^2)
    # (with a margin well above the rounding of n_gamma^2 - |k_t|^2, which cancels near grazing)
    ng2 = 1.0 / med.eta[2]
    R = dr.sqrt(dr.maximum(ng2 - kt2, 0) + 1e3 * cm.machine_eps(ng2) * ng2) * (1 + 1e-3)
    lo = q_v if side > 0 else dr.minimum(-R, q_v)
    hi = dr.maximum(R, q_v) if side > 0 else q_v
    deflate = None
    if known is not None:
        # The incident wave's own sheet: F(q_in) = 0 with F'(q_in) < 0, so the reflected root is
        # the root of G(q) = F(q) / (q − q_in) above q_in, where G(q_in) = F'(q_in) < 0 < G(∞):
        # a safe bracket that needs no vertex.
        mask = known_mask if known_mask is not None else (propagating | True)
        mirror = dr.maximum(2 * q_v - known, known)
        q = dr.select(mask, mirror, q)
        propagating = propagating | mask
        lo = dr.select(mask, known, lo)
        hi = dr.select(mask, dr.maximum(R, dr.abs(known) * (1 + 1e-3)), hi)
        deflate = (mask, known)
    if med.isotropic is True:
        return q, propagating
    if deflate is not None:
        mask, q_known = deflate
        line = sheet_line(med, kt, N, kt2)
    # safeguarded Newton: a step that leaves the bracket, or one from a slope of the wrong sign,
    # bisects the bracket instead (near a conical point the slow sheet is not convex and G is not
    # monotone: Newton with a substitute slope would crawl there for many steps)
    for _ in range(2 if med.uniaxial else settings.newton_iterations):
        F, dF = sheet_function(med, kt, N, q, sigma, kt2)
        if deflate is not None:
            # the incident sheet: Newton steps on the quotient G (root above q_in)
            G = sheet_quotient(med, line, kt, N, q, q_known, sigma)
            # G' = (F' − G) / (q − q_in), exact; it loses digits only where q − q_in is small
            # against the scale of q, and there the curvature estimate serves (G is linear with
            # slope a_σ for quadratic sheets)
            dq = q - q_known
            # (float64: from 1e-8 of the scale, where the quotient still has ~8 digits; a partner
            # across a conical point can lie that close to q_in)
            d_ok = dr.abs(dq) > (1e-8 if cm.is_f64(q) else 1e-4) * (dr.abs(q) + dr.abs(q_known) + 1e-3)
            dG = dr.select(d_ok, (dF - G) / dr.select(d_ok, dq, 1), curv)
            # a measured slope of the wrong sign (G not monotone) gives 0: bisect below
            dG = dr.select(dG > 1e-3 * curv, dG, dr.select(d_ok, 0, curv))
            F = dr.select(mask, G, F)
            dF = dr.select(mask, dG, dF)
        below = F < 0  # inside the sheet
        if side > 0:   # F increases with q on this side
            lo = dr.select(below, q, lo)
            hi = dr.select(below, hi, q)
        else:          # F decreases with q
            hi = dr.select(below, q, hi)
            lo = dr.select(below, lo, q)
        ok = dF != 0
        q_new = q - F / dr.select(ok, dF, 1)
        inside = ok & (q_new >= lo) & (q_new <= hi)
        mid = 0.5 * (lo + hi)
        if deflate is not None:
            # the partner across a conical point can lie within 1e-7 of q_in, where G is flat until
            # very close: bisect geometrically in q − q_in while the bracket spans decades
            d_lo = dr.maximum(lo - q_known, 64 * cm.machine_eps(q) * (dr.abs(q_known) + 1))
            d_hi = hi - q_known
            geo = mask & (d_hi > 1e3 * d_lo)
            mid = dr.select(geo, q_known + dr.sqrt(d_lo * d_hi), mid)
        q = dr.select(inside, q_new, mid)
    return q, propagating


def _polish_on_known_sheet(med, kt, N, kt2, r, own, sg, known, iterations=2):
    """Newton steps on the exact quotient G = (F − F(q_in)) / (q − q_in) for a root ``r`` of the
    incident wave's own sheet (sheet σ where ``own``, −σ elsewhere) that the deflated quartic found:
    the line crosses that sheet four times, and both reflected waves lie on it. Near grazing F' is
    small there, so Newton on F leaves the root eps / F' off (1.1e-11 at ray-cos 2.4e-5, which the
    powers, relative to the small incident flux, turn into 5e-12 in their sum); on G, which has no
    cancellation as q → q_in (:func:`.surface.sheet_quotient`), it is as precise as the incident
    wave's own q. A step is taken only where G' is positive (the root's flux leaves the interface)
    and the step is a correction, not a jump to another root."""
    line = sheet_line(med, kt, N, kt2)
    for sheet in (sg, -sg):
        if sheet not in known:
            continue
        q0, mask = known[sheet]
        on = own if sheet == sg else ~own
        if mask is not None:
            on = on & mask
        for _ in range(iterations):
            G = sheet_quotient(med, line, kt, N, r, q0, sheet)
            _, dF = sheet_function(med, kt, N, r, sheet, kt2)
            dq = r - q0
            ok = on & (dr.abs(dq) > (1e-8 if cm.is_f64(r) else 1e-4) * (dr.abs(r) + dr.abs(q0) + 1e-3))
            dG = (dF - G) / dr.select(ok, dq, 1)  # exact: G' = (F' − G) / (q − q_in)
            ok = ok & (dG > 0)
            step = G / dr.select(ok, dG, 1)
            ok = ok & (dr.abs(step) < 1e-3 * dr.abs(dq))
            r = dr.select(ok, r - step, r)
    return r


def _deflate2(coef, r1, r2):
    """Quartic c4..c0 divided by (q − r1)(q − r2), real r1, r2: quadratic (d2, d1, d0)."""
    c4, c3, c2, c1, _ = coef
    b3 = c4
    b2 = c3 + r1 * b3
    b1 = c2 + r1 * b2
    d2 = b3
    d1 = b2 + r2 * d2
    d0 = b1 + r2 * d1
    return d2, d1, d0


def _deflate_pair(coef, z: C):
    """Quartic divided by (q − z)(q − conj z) = q² − 2 Re z q + |z|²: quadratic (d2, d1, d0)."""
    c4, c3, c2, _, _ = coef
    p = -2 * z.re
    r = z.abs2()
    d2 = c4
    d1 = c3 - p * d2
    d0 = c2 - p * d1 - r * d2
    return d2, d1, d0


def _quadratic_complex_root(d2, d1, d0, side):
    """Root of d2 q² + d1 q + d0 with Im q·side > 0 (the decaying one), or the real one nearest."""
    disc = d1 * d1 - 4 * d2 * d0
    sq = dr.sqrt(dr.abs(disc))
    re = -d1 / (2 * d2)
    im = dr.select(disc < 0, side * sq / (2 * dr.abs(d2)), 0)
    return C(re, im)


def outgoing_q(med, kt, N, side, kt2, settings, known=None, line=None):
    """The two sheets' q on one side: {σ: (q as C, propagating)}.

    Evanescent q come from the Booker quartic deflated by the other sheet's two
    real roots (when that sheet propagates), otherwise from complex Newton
    iteration and deflation by the pair it finds. Deflation keeps a sheet's
    evanescent root from converging onto the other sheet's real one.
    """
    vert = {sg: sheet_vertex(med, kt, N, sg, kt2, settings) for sg in (+1, -1)}
    real = {}
    for sg in (+1, -1):
        kn, km = known.get(sg, (None, None)) if known else (None, None)
        real[sg] = _real_root(med, kt, N, sg, side, kt2, settings, vert[sg], kn, km)
    out = {}
    if med.isotropic is True:
        if line is not None:
            # q² = n² − |k_t|² = (n − n_in)(n + n_in) + q_in²: no cancellation near the critical angle
            n_in, q_in = line
            n_m = cm.rsqrt(med.eta[0])
            q2 = (n_m - n_in) * (n_m + n_in) + q_in * q_in
            prop_l = q2 > 0
            root = dr.sqrt(dr.abs(q2))
        for sg in (+1, -1):
            q_v, F_v, curv = vert[sg]
            q_ev = C(q_v, side * dr.sqrt(dr.maximum(F_v / curv, 0)))
            q, prop = real[sg]
            if line is not None:
                if known is None or sg not in known:
                    prop = prop_l
                    q = side * root
                q_ev = C(0 * root, side * root)
            out[sg] = (C(dr.select(prop, q, q_ev.re), dr.select(prop, 0, q_ev.im)), prop, None)
        return out
    if med.uniaxial:
        # both sheets are quadratics in q (sphere and ellipsoid), which the vertex gives exactly:
        # an evanescent root is q_v ± i sqrt(F_v / a_σ), and no line crosses a sheet four times
        for sg in (+1, -1):
            q_v, F_v, curv = vert[sg]
            q_r, prop = real[sg]
            im = side * dr.sqrt(dr.maximum(F_v / curv, 0))
            if line is not None:
                # the ordinary sphere as an isotropic medium: q² = (n_o − n_in)(n_o + n_in) + q_in²,
                # no cancellation near its cut-off, and q_r = −q_in exactly for an o-wave's partner
                o = ordinary_sheet(med, sg)
                n_in, q_in = line
                n_o = cm.rsqrt(med.eta[1])
                q2 = dr.fma(n_o - n_in, n_o + n_in, q_in * q_in)
                root = dr.sqrt(dr.abs(q2))
                if known and sg in known:
                    km = known[sg][1]
                    o_prop = (q2 > 0) | (True if km is None else km)
                else:
                    o_prop = q2 > 0
                prop = dr.select(o, o_prop, prop)
                q_r = dr.select(o, side * root, q_r)
                im = dr.select(o, side * root, im)
            out[sg] = (C(dr.select(prop, q_r, q_v), dr.select(prop, 0, im)), prop, None, (q_v, curv))
        return out
    coef = booker_quartic(med, kt, N)
    other_side = {}
    for sg in (+1, -1):
        q_o, _ = _real_root(med, kt, N, sg, -side, kt2, settings, vert[sg])
        other_side[sg] = q_o
    # both evanescent: one complex Newton solve, then deflation
    q_v, F_v, curv = vert[+1]
    im_f = side * dr.sqrt(dr.maximum(F_v / curv, 0))
    # start off the real-axis-symmetric line Re q = q_v: when the quartic is even about it
    # (e.g. the normal along a principal axis), Newton from there could never leave it
    # from the sheet's quadratic model (exact for quadratic sheets); where the quartic is even
    # about Re q = q_v (e.g. the normal along a principal axis) Newton from there cannot leave that
    # line, so a second start off it is taken when the first did not converge
    z1 = _complex_newton_quartic(coef, C(q_v, im_f), settings.complex_newton_iterations)
    z2 = _complex_newton_quartic(coef, C(q_v + 0.25 * dr.abs(im_f) + 1e-3, im_f),
                                 settings.complex_newton_iterations)
    r1 = _quartic_value(coef, z1).abs2()
    r2 = _quartic_value(coef, z2).abs2()
    z = cm.cselect(r1 <= r2, z1, z2)
    z = C(z.re, dr.select(z.im * side > 0, z.im, -z.im))
    w = _quadratic_complex_root(*_deflate_pair(coef, z), side)
    w = _complex_newton_quartic(coef, w, 3)  # polish the deflated root on the full quartic
    w = C(w.re, dr.select(w.im * side > 0, w.im, -w.im))
    for sg in (+1, -1):
        q_v, F_v, curv = vert[sg]
        guess = C(q_v, side * dr.sqrt(dr.maximum(F_v / curv, 0)))
        q_r, prop = real[sg]
        o_prop = real[-sg][1]
        r_other = other_side[-sg]
        if known and (-sg) in known:
            # the other sheet is the incident wave's: deflate by the incident root itself (on a
            # line that crosses that sheet four times the bracket search may find another one)
            kq, km = known[-sg]
            r_other = kq if km is None else dr.select(km, kq, r_other)
        d2, d1, d0 = _deflate2(coef, real[-sg][0], r_other)
        defl = _quadratic_complex_root(d2, d1, d0, side)
        q_ev = cm.cselect(o_prop, defl, z if sg > 0 else w)
        if med.isotropic is not False:
            q_ev = cm.cselect(med.isotropic, guess, q_ev)
        # Real roots left after deflation although sheet σ looked evanescent: either the
        # vertex search missed a shallow dip of sheet σ, or (strong biaxial media, near a
        # conical point, near grazing) the other sheet crosses the line four times. Take the
        # remaining root whose energy flows to this side, on whichever sheet vanishes there.
        disc = d1 * d1 - 4 * d2 * d0
        fix = ~prop & o_prop & (disc >= 0)
        if med.isotropic is not False:
            fix = fix & ~med.isotropic
        sq = dr.sqrt(dr.maximum(disc, 0))
        cand = []
        for r in ((-d1 + sq) / (2 * d2), (-d1 - sq) / (2 * d2)):
            Fs, dFs = sheet_function(med, kt, N, r, sg, kt2)
            Fo, dFo = sheet_function(med, kt, N, r, -sg, kt2)
            own = dr.abs(Fs) <= dr.abs(Fo)
            slope = dr.select(own, dFs, dFo)
            cand.append((r, own, slope * side > 0))
        (r1, own1, up1), (r2, own2, up2) = cand
        if known:
            q_known = next(iter(known.values()))[0]
            # (a partner across a conical point can lie within ~1e-8 of q_in: the bar is rounding)
            tol = (1e-12 if cm.is_f64(q_known) else 1e-6) * (dr.abs(q_known) + 1)
            up1 = up1 & (dr.abs(r1 - q_known) > tol)
            up2 = up2 & (dr.abs(r2 - q_known) > tol)
        r = dr.select(up1, r1, r2)
        own = dr.select(up1, own1, own2)
        # a root shared with the other sheet's wave on this side is a (near-)degenerate pair, not
        # a second crossing of the other sheet: it belongs to sheet σ too (keeps the pair distinct)
        q_o = real[-sg][0]
        shared = dr.abs(r - q_o) <= 1e-3 * (dr.abs(q_o) + 1) * (1e-4 if cm.is_f64(q_o) else 1.0)
        own = own | shared
        for _ in range(3):  # polish on the sheet it belongs to
            Fs, dFs = sheet_function(med, kt, N, r, sg, kt2)
            Fo, dFo = sheet_function(med, kt, N, r, -sg, kt2)
            Fx = dr.select(own, Fs, Fo)
            dFx = dr.select(own, dFs, dFo)
            r = dr.select(dFx != 0, r - Fx / dr.select(dFx != 0, dFx, 1), r)
        if known:
            r = _polish_on_known_sheet(med, kt, N, kt2, r, own, sg, known)
        fix = fix & (up1 | up2)
        q_r = dr.select(fix, r, q_r)
        prop = prop | fix
        flipped = fix & ~own
        out[sg] = (C(dr.select(prop, q_r, q_ev.re), dr.select(prop, 0, q_ev.im)), prop, flipped)
    if settings.evanescent_polish:
        poly = sheet_line(med, kt, N, kt2)
        for sg in (+1, -1):
            q, prop, flipped = out[sg]
            qp = _polish_evanescent(med, poly, q, side, settings.evanescent_polish)
            out[sg] = (cm.cselect(prop, q, qp), prop, flipped)
    return out
