"""The interface problem solved: the incident wave, the outgoing waves, the 4×4 boundary conditions.

:func:`solve` builds the incident wave and its basis states, finds the outgoing waves' ``q`` on each
side (:mod:`.roots`) and their fields (:mod:`.waves`), and imposes the continuity of tangential ``E``
and ``H``: a 4×4 complex linear system for the two reflected and the two transmitted amplitudes, one
right-hand side per incident basis state, solved by Gaussian elimination with partial pivoting in
every lane (float64, incidence from a crystal: plus one step of iterative refinement,
:func:`.cmath.solve_complex`).

It also prepares the powers' cross terms (:mod:`.powers`). The cross term between the two waves of
one side (zero for exact eigenmodes of distinct ``q``, by the Lorentz reciprocity argument, but not
for a degenerate pair whose basis is free) is shared between them, so the reported powers add up to
the flux the boundary conditions conserve; float64: an evanescent wave's terms go to the propagating
wave of its side (:attr:`Settings.evanescent_terms`).
"""
from __future__ import annotations

from dataclasses import dataclass

import drjit as dr

from . import cmath as cm
from .cmath import C
from .media import MediumArrays
from .modes import mode_field_real, psi_cross, psi_flux, spherical_sheet, wave_psi
from .roots import outgoing_q
from .surface import sheet_eigenvalue
from .waves import SIDES, SLOTS, Wave, grazing_mirror_fluxes, join_unresolved_pair, make_wave


@dataclass
class Settings:
    """The solve's fixed iteration counts (so kernels have no data-dependent loops) and its
    precision-dependent choices; :meth:`for_precision` gives those of float32 and float64."""

    newton_iterations: int = 16
    split_iterations: int = 4
    complex_newton_iterations: int = 14
    #: Newton steps on the sheet function for biaxial evanescent roots (float64: they take the roots
    #: from ~200 ulp to a few; float32 shows no gain, and they cost ~15 % of a biaxial solve)
    evanescent_polish: int = 2
    #: float64: the normal flux an evanescent wave's computed field carries (its own, and its cross
    #: terms with the propagating wave of its side and with the incident wave) is counted in that
    #: propagating wave's power. For exact eigenmodes these terms vanish; for computed ones they are
    #: the rounding of the field (eps over the pair's conditioning, ~1e-13 of |S| near a cut-off),
    #: which the amplitudes of the boundary solve already contain: without them the sum is off where
    #: the incident flux is small (docs/local-model.md, step 7). float32 keeps them out, so that
    #: solve_checked's energy check still sees an inaccurate evanescent field.
    evanescent_terms: bool = True
    #: steps of iterative refinement of the 4x4 boundary solve (cmath.solve_complex). float64: one
    #: step, which makes the solve componentwise backward stable, so that the fields' small
    #: tangential components (∝ q at grazing incidence) keep their relative precision, which an
    #: ordinary wave grazing into calcite again needs (index-matched, every column nearly parallel:
    #: docs/local-model.md, step 6). float32: no measurable gain (its error is the fields'), so none.
    refine_steps: int = 1

    @staticmethod
    def for_precision(P) -> "Settings":
        if P.name == "float32":
            return Settings(newton_iterations=6, split_iterations=2, complex_newton_iterations=10,
                            evanescent_polish=0, evanescent_terms=False, refine_steps=0)
        return Settings()


@dataclass
class Solution:
    """What :func:`solve` returns: the four outgoing waves and the incident wave's data."""

    waves: list          # [r_fast, r_slow, t_fast, t_slow]
    incident_flux: object
    incident_ray: tuple  # unit Poynting direction of the incident wave
    valid: object        # Bool: the incident energy flows towards the interface
    incident_k: tuple
    incident_E: list     # per incident basis state
    basis_e1: tuple      # transverse basis of the isotropic incident wave (or None)
    basis_e2: tuple
    s_direction: tuple   # e1 of isotropic outgoing waves: normalize(N x k_t) or the incident e1
    total_internal_reflection: object
    normal: tuple
    incident_isotropic: bool

    def wave(self, side: str, slot: str) -> Wave:
        return self.waves[SIDES.index(side) * 2 + SLOTS.index(slot)]


def _frame_tangent(N):
    """A unit vector normal to N (deterministic, continuous away from its switch)."""
    ax = dr.abs(N[0]) < 0.9
    ref = cm.vselect(ax, (1.0 + 0 * N[0], 0 * N[0], 0 * N[0]), (0 * N[0], 1.0 + 0 * N[0], 0 * N[0]))
    return cm.normalize(cm.madd(ref, N, -cm.dot(ref, N)))


def solve(P, incident: MediumArrays, transmitted: MediumArrays, normal, wave_normal, *,
          e1=None, mode=None, settings: Settings | None = None) -> Solution:
    """Solve the interface problem for every lane.

    Parameters
    ----------
    P : crystalbox.jit.Precision
    incident, transmitted : MediumArrays
    normal : unit normal (3-tuple of Float), pointing **into the incident medium**
    wave_normal : unit incident wave normal (``wave_normal · normal < 0``)
    e1 : isotropic incidence only: unit transverse vector defining the incident
         basis ``e1``, ``e2 = wave_normal × e1`` (default: the s direction)
    mode : anisotropic incidence only: +1 (fast) or −1 (slow), a Python int or
           an Int array of ±1 per lane
    """
    settings = settings or Settings.for_precision(P)
    F = P.Float
    N = tuple(x if isinstance(x, F) else F(x) for x in normal)
    s_in = tuple(x if isinstance(x, F) else F(x) for x in wave_normal)
    # unit vectors to working precision: the sheet formulas assume |s| = 1; an input off by δ puts
    # the incident wave off its sheet by ~δ, which a partner wave near its cut-off amplifies
    # ~2000-fold (measured: float64, calcite, |s| - 1 = 6e-8 gave |sum - 1| = 5e-5)
    s_in = cm.normalize(s_in)
    N = cm.normalize(N)
    iso_in = incident.isotropic is True
    if not iso_in and mode is None:
        raise ValueError("an anisotropic incident medium needs mode=+1 (fast) or -1 (slow)")

    # incident wave vector
    if iso_in:
        n_in = cm.rsqrt(incident.eta[0])
    else:
        lam_f = sheet_eigenvalue(incident, s_in, +1)
        lam_s = sheet_eigenvalue(incident, s_in, -1)
        sig = mode if isinstance(mode, int) else None
        if sig is not None:
            n_in = cm.rsqrt(lam_f if sig > 0 else lam_s)
        else:
            n_in = cm.rsqrt(dr.select(mode > 0, lam_f, lam_s))
    k_in = cm.scale(s_in, n_in)
    kt = cm.madd(k_in, N, -cm.dot(k_in, N))
    kt2 = n_in * n_in * cm.norm2(cm.cross(s_in, N))  # |k_t|² without cancellation

    # s direction (e1 of isotropic waves), with the incident e1 at normal incidence
    sdir = cm.cross(N, kt)
    s2 = cm.norm2(sdir)
    if e1 is not None:
        e1v = tuple(x if isinstance(x, F) else F(x) for x in e1)
        fallback = cm.normalize(cm.madd(e1v, N, -cm.dot(e1v, N)))
        fb_ok = cm.norm2(cm.madd(e1v, N, -cm.dot(e1v, N))) > 1e-20
        fallback = cm.vselect(fb_ok, fallback, _frame_tangent(N))
    else:
        fallback = _frame_tangent(N)
    tiny = 1e-30
    u_ref = cm.vselect(s2 > tiny, cm.normalize(sdir), fallback)
    t1 = u_ref
    t2 = cm.cross(N, t1)

    # incident basis states
    if iso_in:
        if e1 is None:
            b1 = cm.normalize(cm.madd(u_ref, s_in, -cm.dot(u_ref, s_in)))
        else:
            b1 = cm.normalize(cm.madd(e1v, s_in, -cm.dot(e1v, s_in)))
        b2 = cm.cross(s_in, b1)
        E_inc = [cm.cv(b1), cm.cv(b2)]
    else:
        if isinstance(mode, int):
            Ei, _, res_in = mode_field_real(incident, k_in, mode, u_ref, with_info=True)
            E_inc = [cm.cv(Ei)]
        else:
            Ef, _, res_in = mode_field_real(incident, k_in, +1, u_ref, with_info=True)
            Es = mode_field_real(incident, k_in, -1, u_ref)
            E_inc = [cm.cv(cm.vselect(mode > 0, Ef, Es))]
        b1 = b2 = None
    kc_in = cm.cv(k_in)
    H_inc = [cm.cv_cross(kc_in, E) for E in E_inc]
    S_inc = cm.poynting(E_inc[0], H_inc[0])
    inc_normal_flux = cm.dot(S_inc, N)
    inc_flux = dr.abs(inc_normal_flux)
    q_in = cm.dot(k_in, N)
    sphere_in = True if iso_in else spherical_sheet(incident, mode, res_in)
    psi_inc = [wave_psi(incident, kc_in, C(q_in), E, H, sphere_in, t1, t2) for E, H in zip(E_inc, H_inc)]
    if iso_in:
        inc_flux = dr.abs(q_in)  # exact for isotropic media (see make_wave)
    elif sphere_in is not False:
        inc_flux = dr.select(sphere_in, dr.abs(psi_flux(psi_inc[0])), inc_flux)
    inc_flux = dr.maximum(inc_flux, 1e-300 if P.name == "float64" else 1e-37)

    # outgoing waves
    waves = []
    partner = {}  # σ: lanes where the reflected wave in slot σ took its grazing flux from the slope
    known = {}
    for sigma in (+1, -1):
        if iso_in or (isinstance(mode, int) and mode == sigma):
            known[sigma] = (q_in, None)     # the incident wave's sheet in every lane
        elif not isinstance(mode, int):
            known[sigma] = (q_in, (mode > 0) if sigma > 0 else (mode < 0))
    for side, med, kn in ((+1, incident, known), (-1, transmitted, None)):
        qs = outgoing_q(med, kt, N, side, kt2, settings, kn, line=(n_in, q_in))
        pair = [make_wave(med, kt, N, sigma, side, u_ref, *qs[sigma]) for sigma in (+1, -1)]
        if side > 0 and not iso_in and incident.isotropic is False:
            partner, inc_flux = grazing_mirror_fluxes(P, incident, kt, N, kt2, k_in, q_in, n_in,
                                                       cm.cv_re(E_inc[0]), res_in, mode, pair, qs, inc_flux)
        if med.isotropic is not True:
            join_unresolved_pair(med, N, t1, *pair)
        waves.extend(pair)

    # boundary conditions: [psi_rf, psi_rs, -psi_tf, -psi_ts] x = -psi_inc
    cols = []
    for i, w in enumerate(waves):
        cols.append(w.psi if i < 2 else [-p for p in w.psi])
    A = [[cols[c][r] for c in range(4)] for r in range(4)]
    B = [[-psi[r] for psi in psi_inc] for r in range(4)]
    # (refined only for incidence from a crystal: with an isotropic incident medium the sums are
    # within 1.1e-15 without it, and isotropic problems are cheap enough for it to cost 0.6x)
    X = cm.solve_complex(A, B, refine=0 if iso_in else settings.refine_steps)
    for i, w in enumerate(waves):
        w.amplitudes = [X[i][b] for b in range(len(E_inc))]

    # share the cross term of each side's pair (see module docstring)
    for side_idx in range(2):
        wf, ws = waves[2 * side_idx], waves[2 * side_idx + 1]
        both = wf.propagating & ws.propagating
        if side_idx == 0:
            both = both & ~cm.as_bool(incident.isotropic, both)
        else:
            both = both & ~cm.as_bool(transmitted.isotropic, both)
        Xc = psi_cross(wf.psi, ws.psi)
        sgn = 1.0 if side_idx == 0 else -1.0
        Xc = C(dr.select(both, Xc.re * sgn, 0), dr.select(both, Xc.im * sgn, 0))
        wf.power_cross = Xc
        ws.power_cross = Xc

    # cross terms of each reflected wave with the incident wave (zero for exact eigenmodes of
    # distinct q; they matter near grazing incidence, where the two q approach each other)
    # (isotropic incident media: exactly zero, so skipped; evaluating it would only add rounding.
    # A mirror partner that took its grazing flux from the sheet's slope: skipped too, as the two
    # fluxes are consistent there, and the cross term of the two nearly equal fields is rounding
    # divided by q_in − q_r, the whole error of the sum next to grazing. Elsewhere it stays: it
    # balances the fields' rounding in their own fluxes. Figures: docs/local-model.md, step 5.)
    for sg, w in zip((+1, -1), waves[:2] if not iso_in else ()):
        w.incident_cross = []
        use = w.propagating & ~cm.as_bool(incident.isotropic, w.propagating)
        if sg in partner:
            use = use & ~partner[sg]
        for pi in psi_inc:
            Xi = psi_cross(w.psi, pi)
            w.incident_cross.append(C(dr.select(use, Xi.re, 0), dr.select(use, Xi.im, 0)))

    if settings.evanescent_terms:
        _absorb_evanescent_terms(waves, incident, transmitted, iso_in, psi_inc)

    tir = ~(waves[2].propagating | waves[3].propagating)
    return Solution(waves=waves, incident_flux=inc_flux, incident_ray=cm.normalize(S_inc),
                    valid=inc_normal_flux < 0, incident_k=k_in, incident_E=E_inc,
                    basis_e1=b1, basis_e2=b2, s_direction=u_ref, total_internal_reflection=tir,
                    normal=N, incident_isotropic=iso_in)


def _absorb_evanescent_terms(waves, incident, transmitted, iso_in, psi_inc):
    """Where one wave of a side propagates and the other is evanescent, the propagating one takes the
    evanescent wave's normal-flux terms: its own flux, the pair's whole cross term and (reflected
    side) its cross terms with the incident wave (see Settings.evanescent_terms). Also where the
    incident wave and its mirror partner took their fluxes from the sheet's slope: a strongly excited
    evanescent wave beside a slope-flux partner (grazing biaxial TIR) needs its terms there too
    (docs/local-model.md, step 7)."""
    for side_idx, med in ((0, incident), (1, transmitted)):
        if med.isotropic is True:
            continue
        sgn = 1.0 if side_idx == 0 else -1.0
        pair = waves[2 * side_idx:2 * side_idx + 2]
        Xc = psi_cross(pair[0].psi, pair[1].psi)
        for j in range(2):
            w, o = pair[j], pair[1 - j]
            take = w.propagating & ~o.propagating
            if med.isotropic is not False:
                take = take & ~med.isotropic
            own = sgn * psi_flux(o.psi)
            inc = []
            if side_idx == 0 and not iso_in:
                for pi in psi_inc:
                    Xi = psi_cross(o.psi, pi)
                    inc.append(C(dr.select(take, Xi.re, 0), dr.select(take, Xi.im, 0)))
            w.absorbed = (dr.select(take, own, 0), inc)
            w.cross_weight = dr.select(take, 1.0, 0.5)
            w.power_cross = C(dr.select(take, sgn * Xc.re, w.power_cross.re),
                              dr.select(take, sgn * Xc.im, w.power_cross.im))
