"""The outgoing waves: a :class:`Wave` from its ``q`` (field, ψ, normal flux), and the grazing fluxes.

A wave's normal flux is ``Re(E × H*) · N``, taken from ψ where that keeps relative precision (waves
on a sphere). Where a ray grazes the interface that difference of O(1) terms keeps only an absolute
precision (~eps / ray-cos), so a grazing ray on a quadratic sheet (uniaxial media), and the incident
wave and its mirror partner on any sheet but a sphere, take the flux from the sheet's slope instead
(``S = ½|k × E|² ∇F``). Near a degeneracy, where the splitting does not resolve the pair's
polarizations, the second wave of a side is built as the complement of the first
(:func:`join_unresolved_pair`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import drjit as dr

from . import cmath as cm
from .cmath import C
from .modes import mode_field_complex, mode_field_real, psi_flux, psi_from_fields, spherical_sheet, wave_psi
from .surface import second_divided_difference, sheet_line


SLOTS = ("fast", "slow")
SIDES = ("reflected", "transmitted")


@dataclass
class Wave:
    """One outgoing wave, a slot of :class:`~.boundary.Solution`: its ``q``, fields and normal flux,
    and the amplitudes and cross-term coefficients its power is made of (:func:`.powers.power`)."""

    side: str            # 'reflected' | 'transmitted'
    slot: str            # 'fast' | 'slow'  (isotropic: 's' | 'p' component)
    propagating: object  # Bool
    q: C                 # normal component of k (complex when evanescent)
    k: tuple             # complex wave vector
    E: tuple             # complex unit electric field
    H: tuple             # complex magnetic field, k x E
    flux: object         # |Re(E x H*) . N| (zero when evanescent)
    wave_normal: tuple   # unit Re(k)
    ray: tuple           # unit Poynting direction
    n: object            # phase index |Re k| (propagating)
    sheet: object = None  # +1 fast / -1 slow: the index-surface sheet the wave lies on (per lane)
    D: tuple = None       # unit D direction (propagating)
    resolved: object = True  # Bool: the pair's splitting resolves this wave's polarization
    amplitudes: list = field(default_factory=list)  # one C per incident basis state
    power_cross: object = None  # the pair's cross flux coefficient (shared half-half)
    incident_cross: list = field(default_factory=list)  # reflected waves: cross flux with each incident state
    psi: list = None      # tangential components (E·t1, E·t2, H·t1, H·t2), see wave_psi
    #: share of the pair's cross term this wave carries: ½ where both propagate, 1 where it takes the
    #: evanescent partner's terms (Settings.evanescent_terms), 0 otherwise
    cross_weight: object = 0.5
    #: the evanescent partner's own normal flux (signed, towards this side) and its incident cross
    #: terms, where this wave takes them (Settings.evanescent_terms), else None
    absorbed: tuple = None


def make_wave(med, kt, N, sigma, side, u_ref, q, prop, flipped=None, vertex=None):
    """The :class:`Wave` of sheet σ (−σ where ``flipped``) on ``side`` with normal component ``q``
    (complex; ``prop``: where it propagates): its field, ψ on the frame (``u_ref``, N × ``u_ref``) and
    its normal flux. ``vertex`` (uniaxial media): the sheet's (q_v, a_σ), for grazing rays' slope flux."""
    k_re = cm.madd(kt, N, q.re)
    k = (C(k_re[0], N[0] * q.im), C(k_re[1], N[1] * q.im), C(k_re[2], N[2] * q.im))
    E_r, D_r, resolved = mode_field_real(med, k_re, sigma, u_ref, flipped, with_info=True)
    E_prop = cm.cv(E_r)
    E_ev = mode_field_complex(med, k, sigma, u_ref)
    E = cm.cv_select(prop, E_prop, E_ev)
    H = cm.cv_cross(k, E)
    S = cm.poynting(E, H)
    flux_n = dr.abs(cm.dot(S, N))
    # isotropic media: E ⊥ k exactly, so Re(E × H*)·N = q |E|² = q; evaluating the cross products
    # instead loses precision as q -> 0 (grazing waves). (Wholly isotropic media take it from ψ below.)
    if med.isotropic is True:
        pass
    elif med.isotropic is not False:
        flux_n = dr.select(med.isotropic, dr.abs(q.re), flux_n)
    elif vertex is not None:
        # quadratic sheets (uniaxial): S = ½|k × E|² ∇_k F, so the normal flux is ½|k × E|² |F'(q)|
        # with F'(q) = 2 a_σ (q − q_v) exactly: relative precision as q → q_v (grazing rays), where
        # Re(E × H*)·N keeps only an absolute one
        # (used for grazing rays only, and only where the splitting resolves the polarization: near an
        # optic axis E may be a mix of the two sheets' modes, for which the Poynting flux is the one)
        use = cm.as_bool(resolved, prop) & _grazing(vertex, q.re, cm.norm(k_re))
        flux_n = dr.select(use, _quadratic_flux(k_re, E_r, q.re, vertex), flux_n)
    t2 = cm.cross(N, u_ref)
    sphere = spherical_sheet(med, sigma, resolved) if flipped is None else False
    psi = wave_psi(med, k, q, E, H, sphere, u_ref, t2)
    # on a sphere E ⊥ k: the flux q(|α|² + |β|²) from ψ, relative precision as q -> 0
    if sphere is True:
        flux_n = dr.abs(psi_flux(psi))
    elif sphere is not False:
        flux_n = dr.select(sphere, dr.abs(psi_flux(psi)), flux_n)
    flux = dr.select(prop, flux_n, 0)
    return Wave(
        side="reflected" if side > 0 else "transmitted",
        slot="fast" if sigma > 0 else "slow",
        propagating=prop,
        q=q,
        k=k,
        E=E,
        H=H,
        flux=flux,
        wave_normal=cm.normalize(k_re),
        ray=cm.normalize(S),
        n=cm.norm(k_re),
        sheet=(sigma if flipped is None else dr.select(flipped, -sigma, sigma)),
        D=D_r,
        resolved=resolved,
        psi=psi,
    )


#: ray-cos below which a wave on a quadratic sheet takes its normal flux from the sheet's slope
#: (with the float64 solve refined and the evanescent terms kept, the fields' own fluxes are the
#: consistent ones above it; docs/local-model.md, step 5, compares bars)
GRAZING_RAY_COS = 2e-3


def _grazing(vertex, q, n, delta=None):
    """Bool: the ray of a wave at q on a quadratic sheet is within ~GRAZING_RAY_COS of the interface
    (|F'(q)| = 2a|q − q_v| against |∇F| ≈ 2/n)."""
    q_v, curv = vertex
    d = dr.abs(q - q_v) if delta is None else delta
    return curv * d * n < GRAZING_RAY_COS


def _quadratic_flux(k, E, q, vertex, delta=None):
    """½|k × E|² |F'(q)| on a quadratic sheet with vertex (q_v, a): F'(q) = 2a (q − q_v)."""
    q_v, curv = vertex
    d = dr.abs(q - q_v) if delta is None else delta
    return cm.norm2(cm.cross(k, E)) * curv * d


def grazing_mirror_fluxes(P, incident, kt, N, kt2, k_in, q_in, n_in, E_in, res_in, mode, pair, qs, inc_flux):
    """Normal fluxes of the incident wave and its mirror partner (the reflected wave on the incident
    sheet nearest q_in, in either slot) where both rays graze, from the sheet's slope: S = ½|k × E|² ∇F, so the flux is
    ½|k × E|² |F'(q)|, and both slopes are taken from one difference so that their ratio keeps full
    precision (from Re(E × H*)·N each carries ~eps / ray-cos, which R = |r|² F_r / F_in would inherit).

    Quadratic sheets (uniaxial): F'(q) = 2a(q − q_v), with the incident wave's |q − q_v| for both.
    Biaxial sheets: with D = q_r − q_in (the root of the exact quotient G, precise as q_r → q_in) and
    F(q_in) = F(q_r), F'(q_in) = −D F[q_in, q_in, q_r] and F'(q_r) = D F[q_in, q_r, q_r] (second
    divided differences in closed form, :func:`second_divided_difference`); used only where the sheet is smooth
    between the roots (not next to a conical point) and both rays graze (a far partner would gain
    nothing).
    Sets the partner's flux in place. Returns ({σ: lanes where the wave in slot σ (fast +1, slow −1)
    is the partner taking this flux}, the incident flux).
    """
    floor = 1e-300 if P.name == "float64" else 1e-37
    part = dict(zip((+1, -1), pair))
    sig = mode if isinstance(mode, int) else dr.select(mode > 0, P.Float(1.0), P.Float(-1.0))

    def candidate(w):
        """(q, E, k, ray, propagating, a propagating resolved wave of the incident sheet)."""
        on = w.sheet == sig
        on = on if not isinstance(on, bool) else (w.propagating | True) & on
        return (w.q.re, cm.cv_re(w.E), cm.cv_re(w.k), w.ray, w.propagating,
                w.propagating & cm.as_bool(w.resolved, w.propagating) & on)

    if isinstance(mode, int):
        mine, other = candidate(part[mode]), candidate(part[-mode])
    else:
        f, sl = candidate(part[+1]), candidate(part[-1])
        mine, other = (tuple(_select(mode > 0, a, b) for a, b in zip(x, y)) for x, y in ((f, sl), (sl, f)))
    # the partner is the reflected wave on the incident sheet nearest q_in: where the line crosses
    # that sheet four times both reflected waves lie on it, and the deflated quartic may have put the
    # mirror partner in the other slot (as the other sheet's wave, flipped onto this one)
    swap = other[5] & (dr.abs(other[0] - q_in) < dr.abs(mine[0] - q_in))
    (q_r, E_r, k_r, _, _, ok), (_, _, _, o_ray, o_prop, _) = (
        tuple(_select(swap, a, b) for a, b in zip(x, y)) for x, y in ((other, mine), (mine, other)))
    ok = ok & cm.as_bool(res_in, ok)
    # not on a spherical sheet (ordinary waves): their ψ and fluxes are precise as they stand (wave_psi)
    if incident.uniaxial:
        ok = ok & ~spherical_sheet(incident, sig, res_in)
    # not where the other reflected wave's ray grazes too: its Poynting flux and its cross term with
    # the incident wave carry the fields' rounding (~eps / ray-cos), which only the fields' own
    # fluxes balance (measured: (1.3, 1.4, 1.5) slow wave, incident and fast reflected ray-cos
    # 6e-4, the slow partner's 1e-2: 1.1e-12 with the slopes, 4e-16 without)
    ok = ok & ~(o_prop & (dr.abs(cm.dot(o_ray, N)) < GRAZING_RAY_COS))
    if incident.uniaxial:
        verts = {sg: qs[sg][3] for sg in (+1, -1)}
        vin = verts[mode] if isinstance(mode, int) else tuple(
            dr.select(mode > 0, a, b) for a, b in zip(verts[+1], verts[-1]))
        delta = dr.abs(q_in - vin[0])
        graze = ok & _grazing(vin, q_in, n_in, delta)
        flux_in = _quadratic_flux(k_in, E_in, q_in, vin, delta)
        flux_r = _quadratic_flux(k_r, E_r, q_r, vin, delta)
    else:
        line = sheet_line(incident, kt, N, kt2)
        dd_in = second_divided_difference(incident, line, kt, N, q_in, q_r, sig)
        dd_r = second_divided_difference(incident, line, kt, N, q_r, q_in, sig)
        D = dr.abs(q_r - q_in)
        a_n = line[0]
        tame = (dd_in * dd_r > 0) & (dr.abs(dd_in) < 8 * a_n) & (dr.abs(dd_r) < 8 * a_n)
        graze = (ok & tame & (D * dr.abs(dd_in) * n_in < 2 * GRAZING_RAY_COS)
                 & (D * dr.abs(dd_r) * n_in < 2 * GRAZING_RAY_COS))
        flux_in = 0.5 * cm.norm2(cm.cross(k_in, E_in)) * D * dr.abs(dd_in)
        flux_r = 0.5 * cm.norm2(cm.cross(k_r, E_r)) * D * dr.abs(dd_r)
    partner = {}
    slot = dr.select(swap, -sig, sig) * (1 + 0 * q_in)  # the partner's slot: ±1 per lane
    for sg, w in part.items():
        partner[sg] = graze & (slot == sg)
        w.flux = dr.select(partner[sg], flux_r, w.flux)
    return partner, dr.select(graze, dr.maximum(flux_in, floor), inc_flux)


def _select(mask, a, b):
    """dr.select over a scalar or a 3-tuple."""
    return cm.vselect(mask, a, b) if isinstance(a, tuple) else dr.select(mask, a, b)


def join_unresolved_pair(med, N, t1, wf: Wave, ws: Wave):
    """Near a degeneracy the eigenvector angle of each wave is rounding noise, and two waves
    computed independently may come out with the same polarization (a singular boundary
    system). Where the splitting does not resolve them, build the slow wave's D as the
    complement of the fast one's, D_s = k̂_s × D_f: any orthogonal pair is then a valid choice
    to within the unresolved splitting."""
    both = wf.propagating & ws.propagating & ~(cm.as_bool(wf.resolved, wf.propagating)
                                                & cm.as_bool(ws.resolved, ws.propagating))
    k_s = cm.cv_re(ws.k)
    khat = cm.normalize(k_s)
    D = cm.normalize(cm.cross(khat, wf.D))
    E = cm.normalize(med.apply_eta(D))
    if med.isotropic is not False:
        both = both & ~med.isotropic
    Ec = cm.cv_select(both, cm.cv(E), ws.E)
    H = cm.cv_cross(ws.k, Ec)
    S = cm.poynting(Ec, H)
    ws.E, ws.H = Ec, H
    ws.D = cm.vselect(both, D, ws.D)
    gen = psi_from_fields(Ec, H, t1, cm.cross(N, t1))
    ws.psi = [cm.cselect(both, g, p) for g, p in zip(gen, ws.psi)]
    ws.flux = dr.select(both, dr.abs(psi_flux(gen)), ws.flux)
    ws.ray = cm.vselect(both, cm.normalize(S), ws.ray)
