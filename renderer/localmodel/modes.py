"""The fields of a wave: its eigen-polarization and its tangential components ψ.

For a real ``k`` the electric displacement ``D`` of each wave is the eigenvector of ``eta`` restricted
to the plane normal to ``k`` (the angle ``phi = ½ atan2(2 A_uv, A_uu − A_vv)`` on a basis ``u, v``
normal to ``k``, ``u`` the s direction); ``E = eta D``, ``H = k × E`` (reduced units). In an isotropic
medium the pair is exactly (s, p); in a uniaxial one it is a closed form (``D_e`` along the optic
axis' projection onto the wavefront, ``D_o = k̂ × D_e``). Evanescent fields are the null vector of
``k k^T − (k·k) I + epsilon`` (complex ``k``), or closed forms in uniaxial media
(``D_o = k × c``, ``D_e = k × D_o``).

Each wave enters the boundary solve and every normal flux through its tangential components
``ψ = (E·t1, E·t2, H·t1, H·t2)`` (:func:`wave_psi`; closed forms for waves on a sphere), with the
normal flux :func:`psi_flux` and the cross term of two waves :func:`psi_cross`.
"""
from __future__ import annotations

import drjit as dr

from . import cmath as cm
from .cmath import C
from .surface import ordinary_sheet


def mode_field_real(med, k, sigma, u_ref, flipped=None, with_info=False):
    """Unit E (real) for a propagating wave of sheet σ (−σ where ``flipped``) with real k."""
    khat = cm.normalize(k)
    u = cm.normalize(cm.madd(u_ref, khat, -cm.dot(khat, u_ref)))
    v = cm.cross(khat, u)
    if med.isotropic is True:
        D = u if sigma > 0 else v
    else:
        # D: the eigenvectors of eta restricted to the plane normal to k, on the basis (u, v)
        eu = med.apply_eta(u)
        ev = med.apply_eta(v)
        Auu = cm.dot(u, eu)
        Avv = cm.dot(v, ev)
        Auv = cm.dot(u, ev)
        # how well the splitting resolves the pair, in units of the rounding of A's entries
        split = dr.sqrt(dr.square(Auu - Avv) + 4 * dr.square(Auv))
        resolved = split > (1e5 if cm.is_f64(split) else 3e2) * cm.machine_eps(split) * med.trace
        phi = 0.5 * dr.atan2(2 * Auv, Auu - Avv)
        sn, cs = dr.sincos(phi)
        D_fast = cm.add(cm.scale(u, cs), cm.scale(v, sn))
        D_slow = cm.sub(cm.scale(v, cs), cm.scale(u, sn))
        if med.uniaxial:
            # uniaxial: D_e along the optic axis' projection onto the wavefront, D_o = k̂ × D_e, in
            # closed form (error ~eps / |k̂ × c|, where the eigenvector of the restricted η carries
            # eps / splitting and the splitting vanishes as |k̂ × c|²: at 3e-6 rad from the axis the
            # eigenvector leaves wave-equation residuals of 1.5e-12)
            c_ax = med.b1
            pe = cm.madd(c_ax, khat, -cm.dot(c_ax, khat))
            # (a second pass: near the axis the first leaves a k̂ component of ~eps / |k̂ × c|)
            pe = cm.madd(pe, khat, -cm.dot(pe, khat))
            ok_e = cm.norm2(pe) > 0
            De = cm.vselect(ok_e, cm.normalize(pe), u)
            Do = cm.cross(khat, De)
            o_fast = ordinary_sheet(med, +1)
            D_fast = cm.vselect(o_fast, Do, De)
            D_slow = cm.vselect(o_fast, De, Do)
            # resolved where the projection's direction is known to ~1e-3 relative or better
            resolved = resolved | (cm.norm2(pe) > dr.square(1e3 * cm.machine_eps(pe[0])))
        D = D_fast if sigma > 0 else D_slow
        if flipped is not None:
            D = cm.vselect(flipped, D_slow if sigma > 0 else D_fast, D)
        if med.isotropic is not False:
            D = cm.vselect(med.isotropic, u if sigma > 0 else v, D)
    E = D if med.isotropic is True else cm.normalize(med.apply_eta(D))
    if with_info:
        return E, D, (True if med.isotropic is True else resolved)
    return E


def mode_field_complex(med, k, sigma, u_ref):
    """Unit complex E for an evanescent wave (complex k) of sheet σ."""
    kk = cm.cv_dot(k, k)
    # isotropic closed form: s = u_ref, p = (k x s)/n
    s = cm.cv(u_ref)
    n_iso = cm.csqrt(kk)
    p = cm.cv_scale(cm.cv_cross(k, s), C(1 + 0 * kk.re) / n_iso)
    E_iso = s if sigma > 0 else p
    if med.isotropic is True:
        return cm.cv_normalize(E_iso)
    if med.uniaxial:
        # uniaxial: in closed form, D_o = k × c and D_e = k × D_o (complex k), E = η D. The null
        # vector carries eps over the pair's separation, which vanishes where the ordinary and the
        # extraordinary evanescent roots approach each other (measured: aragonite -> calcite,
        # transmitted κ 0.1679 and 0.1674). k × c cannot vanish for an evanescent k (it would need
        # k_t ∥ c ∥ N, i.e. k_t = 0); the isotropic form stands in where it does.
        c_ax = cm.cv(med.b1)
        Do = cm.cv_cross(k, c_ax)
        De = cm.cv_cross(k, Do)
        o = ordinary_sheet(med, sigma)
        E = cm.cv_normalize(cm.cv_select(o, Do, cm.cv_tensor_apply(med.eta, med.axes, De)))
        ok = cm.cv_norm2(Do) > 0
        if med.isotropic is not False:
            ok = ok & ~med.isotropic
        return cm.cv_select(ok, E, cm.cv_normalize(E_iso))
    # null vector of M = k k^T - (k.k) I + epsilon, from cross products of its rows
    eps_axes = med.axes
    inv = [1.0 / e for e in med.eta]
    rows = []
    for i in range(3):
        ei = [0.0, 0.0, 0.0]
        ei[i] = 1.0
        # epsilon e_i = sum_j eps_j a_j (a_j . e_i)
        eps_col = [sum(inv[j] * eps_axes[j][i] * eps_axes[j][m] for j in range(3)) for m in range(3)]
        row = tuple(k[i] * k[m] + C(eps_col[m]) - (kk if m == i else C(0 * kk.re)) for m in range(3))
        rows.append(row)
    cands = [cm.cv_cross(rows[0], rows[1]), cm.cv_cross(rows[1], rows[2]), cm.cv_cross(rows[2], rows[0])]
    norms = [cm.cv_norm2(c) for c in cands]
    best = cands[0]
    bn = norms[0]
    for c, nn in zip(cands[1:], norms[1:]):
        take = nn > bn
        best = cm.cv_select(take, c, best)
        bn = dr.select(take, nn, bn)
    E = cm.cv_normalize(best)
    if med.isotropic is not False:
        E = cm.cv_select(med.isotropic, cm.cv_normalize(E_iso), E)
    return E


def psi_from_fields(E, H, t1, t2):
    return [cm.cv_dot_real(E, t1), cm.cv_dot_real(E, t2), cm.cv_dot_real(H, t1), cm.cv_dot_real(H, t2)]


def spherical_sheet(med, sigma, resolved=True):
    """Bool per lane (or a Python bool): sheet σ is a sphere |k| = n (isotropic media; the ordinary
    sheet of a uniaxial one, where its polarization is resolved), whose waves have E ⊥ k."""
    if med.isotropic is True:
        return True
    if med.uniaxial:
        o = ordinary_sheet(med, sigma) if isinstance(sigma, int) else dr.select(
            sigma > 0, ordinary_sheet(med, +1), ordinary_sheet(med, -1))
        return o & cm.as_bool(resolved, o)
    if med.isotropic is False:
        return False
    return med.isotropic


def wave_psi(med, k, q: C, E, H, sphere, t1, t2):
    """Tangential components (E·t1, E·t2, H·t1, H·t2) of a wave, which the boundary solve and
    every normal flux use (S·N = Re(E_1 H_2* − E_2 H_1*), as t1 × t2 = N).

    Waves on a sphere |k| = n (``sphere``): from E = α t1 + β p, p = k × t1 / n (k · t1 = 0), in
    closed form: ψ = (α, β q / n, −n β, α q). Projecting E and H instead leaves E·t2 and H·t2, which
    vanish with q, only an absolute precision: an E off k by eps then carries a flux error eps / q
    (an ordinary wave grazing into calcite again, index-matched: 2.6e-11 of the sum at q = 1e-5).
    ``k``: complex wave vector; the sphere's n is real even for an evanescent wave (k·k = n²).
    """
    if sphere is False:
        return psi_from_fields(E, H, t1, t2)
    n = cm.rsqrt(med.eta[1])
    inv_n = 1.0 / n
    p = cm.cv_scale(cm.cv_cross(k, cm.cv(t1)), inv_n)
    a = cm.cv_dot_real(E, t1)
    b = cm.cv_dot(E, p)
    sph = [a, b * q * inv_n, -(b * n), a * q]
    if sphere is True:
        return sph
    return [cm.cselect(sphere, x, y) for x, y in zip(sph, psi_from_fields(E, H, t1, t2))]


def psi_flux(psi):
    """Re(E_1 H_2* − E_2 H_1*): the normal energy flux of a field with tangential components ψ."""
    return psi[0].mul_conj(psi[3]).re - psi[1].mul_conj(psi[2]).re


def psi_cross(pa, pb):
    """X with Re(a conj(b) X) the cross term of the normal flux of a ψa + b ψb."""
    x = pa[0].mul_conj(pb[3]) - pa[1].mul_conj(pb[2])
    y = pa[3].mul_conj(pb[0]) - pa[2].mul_conj(pb[1])
    return x + y
