r"""The local model: a plane wave at a planar interface between two media.

This is the one procedure the paper's numerical tests (section 3) verify and
the renderer runs at every crystal interface. It is written once, vectorised
over lanes with Dr.Jit, and generic over precision: the renderer calls it with
``float32`` arrays inside its kernels, the verification suite and the protocol
server (:mod:`crystalbox.verify.server`) with ``float64``.

Physics (Born & Wolf ch. 15; Fedorov & Filippov 1976). Media are lossless,
non-magnetic, with a real symmetric relative permittivity ``epsilon``; we use
its inverse ``eta = epsilon^-1`` with principal values
``eta_alpha >= eta_beta >= eta_gamma`` (``1/n_alpha^2 ...``) along principal
axes ``a_alpha, a_beta, a_gamma``. Wave vectors ``k`` are in units of the
vacuum wavenumber, so ``|k| = n`` (the phase index) for a propagating wave.

* **Tangential matching.** Every outgoing wave shares the incident wave's
  tangential wave vector ``k_t``; ``k = k_t + q N`` with ``N`` the unit normal
  pointing into the incident medium.
* **Index surface, one sheet at a time.** For a real wave vector the two
  eigenvalues of ``eta`` restricted to the plane normal to ``k`` are
  (Born & Wolf §15.3, with the angles to the binormals ``b_1, b_2``)

  .. math:: \lambda_\pm |k|^2 = \tfrac12\left[\operatorname{tr}\eta\,|k|^2 - k\cdot\eta k
            \pm (\eta_\alpha-\eta_\gamma)\,|k\times b_1|\,|k\times b_2|\right]

  and a propagating wave on sheet ``±`` satisfies ``F_±(q) = λ_±|k|^2 − 1 = 0``
  ("+" is the fast wave: larger ``λ``, smaller index). Solving each sheet on its
  own, instead of the Booker quartic ``det(k k^T − |k|^2 I + epsilon) = 0``,
  keeps full precision where the two sheets meet (optic axes, binormals): the
  splitting term is a product of norms, never a difference of nearly equal
  numbers. Each root is found by safeguarded Newton iteration inside a bracket,
  and is assigned to the reflected or the transmitted side by the sign of the
  normal energy flux (``dF/dq``), not by the sign of ``q`` (in an anisotropic
  medium a reflected wave normal may point towards the interface).
* **Evanescent waves** (``F_± > 0`` on the whole line: total internal
  reflection, or one sheet cut off) have complex ``q``; they are found by complex
  Newton iteration on the Booker quartic from the quadratic model of the sheet,
  taking the root that decays away from the interface, and carry no power.
* **Eigen-polarizations.** For a real ``k`` the electric displacement ``D`` of
  each wave is the eigenvector of the restricted ``eta`` (the angle
  ``phi = ½ atan2(2 A_uv, A_uu − A_vv)`` on a basis ``u, v`` normal to ``k``,
  ``u`` the s direction); ``E = eta D``, ``H = k × E`` (reduced units). In an
  isotropic medium the pair is exactly (s, p). Evanescent fields are the null
  vector of ``k k^T − (k·k) I + epsilon`` (complex ``k``), or closed forms in
  uniaxial media (``D_o = k × c``, ``D_e = k × D_o``).
* **Boundary conditions.** Continuity of tangential ``E`` and ``H``: a 4×4
  complex linear system for the two reflected and the two transmitted
  amplitudes, one right-hand side per incident basis state, solved by Gaussian
  elimination with partial pivoting in every lane (float64, incidence from a
  crystal: plus one step of iterative refinement). Each wave enters through its
  tangential components ψ (:func:`wave_psi`; closed forms for waves on a sphere).
* **Powers** are normal energy fluxes ``Re(E × H*) · N`` (from ψ) relative to
  the incident one. The cross term between the two waves of one side (zero for
  exact eigenmodes of distinct ``q``, by the Lorentz reciprocity argument, but
  not for a degenerate pair whose basis is free) is shared between them, so
  the reported powers add up to the flux the boundary conditions conserve
  (float64: an evanescent wave's terms go to the propagating wave of its side).
  docs/local-model.md gives the method step by step, with what each step fixed.

API
---
``medium(P, n, axes, isotropic=None)`` builds :class:`MediumArrays` from principal
indices sorted ascending (``n_alpha <= n_beta <= n_gamma``) and their axes.
``solve(P, incident, transmitted, normal, wave_normal, e1=..., mode=...)``
returns :class:`Solution` with four :class:`Wave` slots, ``reflected`` and
``transmitted`` × ``fast`` and ``slow`` (in an isotropic medium the slots are
the s and p components of one wave). Polarization transfer: for each wave,
``amplitudes`` holds one complex amplitude per incident basis state (isotropic
incidence: the states ``e1`` and ``e2 = wave_normal × e1``; anisotropic
incidence: the one incident mode), normalised so that ``|a|² · flux_ratio`` is
the power. Helpers :func:`power`, :func:`power_row`, :func:`iso_stokes` and
:func:`iso_mueller` turn these into what the renderer and the protocol need.
"""
from __future__ import annotations

from dataclasses import dataclass

import drjit as dr

from . import cmath as cm
from .cmath import C
from .media import MediumArrays, medium  # noqa: F401  (public names, re-exported)
from .modes import mode_field_real, psi_cross, psi_flux, spherical_sheet, wave_psi
from .roots import outgoing_q
from .surface import phase_index, sheet_eigenvalue  # noqa: F401  (public names, re-exported)
from .waves import GRAZING_RAY_COS, SIDES, SLOTS, Wave, grazing_mirror_fluxes, join_unresolved_pair, make_wave  # noqa: F401  (public names, re-exported)


@dataclass
class Settings:
    """Iteration counts of the root finders (fixed, so kernels have no data-dependent loops)."""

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
    #: which the amplitudes of the boundary solve already contain: dropping them left the sum off
    #: by up to 3e-12 where the incident flux was small. float32 keeps them out, so that
    #: solve_checked's energy check still sees an inaccurate evanescent field.
    evanescent_terms: bool = True
    #: steps of iterative refinement of the 4x4 boundary solve (cmath.solve_complex). float64: one
    #: step, which makes the solve componentwise backward stable, so that the fields' small
    #: tangential components (∝ q at grazing incidence) keep their relative precision: an ordinary
    #: wave grazing into calcite again (index-matched, every column nearly parallel) went from
    #: 2e-11 (q = 3e-7) and 1.4e-10 (q = 7e-9) off in the power sum to <= 1.6e-13. float32: no
    #: measurable gain (its error is the fields'), so none.
    refine_steps: int = 1

    @staticmethod
    def for_precision(P) -> "Settings":
        if P.name == "float32":
            return Settings(newton_iterations=6, split_iterations=2, complex_newton_iterations=10,
                            evanescent_polish=0, evanescent_terms=False, refine_steps=0)
        return Settings()


# ----------------------------------------------------------------------------- waves


@dataclass
class Solution:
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
        n_in = dr.rsqrt(incident.eta[0])
    else:
        lam_f = sheet_eigenvalue(incident, s_in, +1)
        lam_s = sheet_eigenvalue(incident, s_in, -1)
        sig = mode if isinstance(mode, int) else None
        if sig is not None:
            n_in = dr.rsqrt(lam_f if sig > 0 else lam_s)
        else:
            n_in = dr.rsqrt(dr.select(mode > 0, lam_f, lam_s))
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
    partner = {}  # σ: lanes where the reflected wave of sheet σ took its grazing flux from the slope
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
    # divided by q_in − q_r: measured, it was the whole error, e.g. verify cases 1e-6 from grazing
    # went from 1e-11..1e-10 to ~1e-15. Elsewhere it stays: dropped on every lane, the float64 sums
    # of biaxial media got 10x worse.)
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
    incident wave and its mirror partner took their fluxes from the sheet's slope (measured over
    4.2e6 cases per pair: two grazing biaxial TIR cases, a strongly excited evanescent fast wave
    beside a slope-flux partner, went from 1.2e-12 and 1.7e-12 to 2.2e-13 and 6e-15)."""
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


def _incident_cross_power(amplitudes, J, crosses):
    """Re Σ_c (Σ_b a_b J_bc) X_c: the cross terms of a wave with the incident basis states."""
    acc = None
    for c, Xc in enumerate(crosses):
        t = None
        for b, a in enumerate(amplitudes):
            u = a * J[b][c]
            t = u if t is None else t + u
        u = (t * Xc).re
        acc = u if acc is None else acc + u
    return acc


# ----------------------------------------------------------------------------- derived quantities


def incident_coherency(stokes):
    """2×2 coherency J_bc = <E_b E_c*> from Stokes (S0..S3) on (e1, e2)."""
    S0, S1, S2, S3 = stokes
    return [[C(0.5 * (S0 + S1)), C(0.5 * S2, -0.5 * S3)],
            [C(0.5 * S2, 0.5 * S3), C(0.5 * (S0 - S1))]]


def _quad(a, J, b):
    """sum_bc a_b J_bc conj(b_c)"""
    acc = None
    for i in range(len(a)):
        for j in range(len(b)):
            t = a[i] * J[i][j] * b[j].conj()
            acc = t if acc is None else acc + t
    return acc


def power(sol: Solution, wave: Wave, stokes=None):
    """Power of one wave slot (fraction of the incident flux, times S0 for isotropic incidence).

    ``stokes``: the incident Stokes vector (isotropic incidence) or None
    (anisotropic incidence: the incident mode with unit power).
    """
    J = incident_coherency(stokes) if stokes is not None else [[C(1.0 + 0 * sol.incident_flux)]]
    if stokes is None and len(wave.amplitudes) == 2:
        raise ValueError("isotropic incidence needs the incident Stokes vector")
    ratio = wave.flux / sol.incident_flux
    p = _quad(wave.amplitudes, J, wave.amplitudes).re * ratio
    # the pair's cross-term share
    i = sol.waves.index(wave)
    other = sol.waves[i ^ 1]
    cross = _quad(sol.waves[i & ~1].amplitudes, J, sol.waves[(i & ~1) + 1].amplitudes)
    p = p + wave.cross_weight * (cross * wave.power_cross).re / sol.incident_flux
    if wave.incident_cross:
        p = p + _incident_cross_power(wave.amplitudes, J, wave.incident_cross) / sol.incident_flux
    if wave.absorbed is not None:
        own, inc = wave.absorbed
        p = p + _quad(other.amplitudes, J, other.amplitudes).re * own / sol.incident_flux
        if inc:
            p = p + _incident_cross_power(other.amplitudes, J, inc) / sol.incident_flux
    return dr.select(wave.propagating, p, 0) + 0 * other.flux


def power_row(sol: Solution, wave: Wave):
    """4-vector w with power(wave) = w · S_in for isotropic incidence (linear in the Stokes vector)."""
    rows = []
    for j in range(4):
        e = [0.0, 0.0, 0.0, 0.0]
        e[j] = 1.0
        S = tuple(0 * sol.incident_flux + x for x in e)
        rows.append(power(sol, wave, S))
    return rows


def iso_jones(sol: Solution, side: str):
    """Jones matrix T (rows s, p of the outgoing isotropic wave; columns: incident basis states).

    Scaled so that |T E|² is the power: entries are amplitudes × sqrt(flux ratio).
    """
    wf, ws = sol.wave(side, "fast"), sol.wave(side, "slow")
    f = dr.sqrt(wf.flux / sol.incident_flux)
    return [[a * f for a in wf.amplitudes], [a * f for a in ws.amplitudes]]


def _stokes_from_coherency(J):
    """Stokes on (e1, e2) from J_ij = <E_i E_j*>."""
    S0 = J[0][0].re + J[1][1].re
    S1 = J[0][0].re - J[1][1].re
    S2 = 2 * J[0][1].re
    S3 = -2 * J[0][1].im
    return (S0, S1, S2, S3)


def iso_stokes(sol: Solution, side: str, stokes=None):
    """Outgoing Stokes vector (S0 = power) of the isotropic wave on ``side``.

    Basis: e1 = ``sol.s_direction``, e2 = wave_normal × e1.
    """
    T = iso_jones(sol, side)
    Jin = incident_coherency(stokes) if stokes is not None else [[C(1.0 + 0 * sol.incident_flux)]]
    Jout = [[_quad(T[i], Jin, T[j]) for j in range(2)] for i in range(2)]
    return _stokes_from_coherency(Jout)


def iso_mueller(sol: Solution, side: str):
    """4×4 Mueller matrix (list of rows) from the incident Stokes (on e1, e2) to the outgoing one."""
    cols = []
    for j in range(4):
        e = [0.0, 0.0, 0.0, 0.0]
        e[j] = 1.0
        cols.append(iso_stokes(sol, side, tuple(0 * sol.incident_flux + x for x in e)))
    return [[cols[j][i] for j in range(4)] for i in range(4)]


def mode_stokes_out(sol: Solution, side: str):
    """Anisotropic incidence into an isotropic wave: outgoing Stokes for unit incident power."""
    return iso_stokes(sol, side, None)


def degenerate_rebasis(sol: Solution, wf: Wave, ws: Wave, stokes, entries: list, scale: float = 1.0):
    """Protocol post-step for an exactly degenerate wave normal (lane 0, float64, NumPy).

    Along an optic axis or a binormal the two waves of one side share ``k`` and any
    basis of their polarization plane is a valid pair of eigenwaves. The protocol
    asks for the pair that diagonalises the side's coherency: with ``Q`` the
    Hermitian form of the normal energy flux on the pair's amplitudes and ``C``
    their coherency, take ``V`` with ``V† Q V = I`` and ``V⁻¹ C V⁻†`` diagonal
    (``Q = L L†``, ``V = L^-† W``, ``W`` the eigenvectors of ``L† C L``); the
    eigenvalues are the two waves' powers (linearly polarized light then puts all
    power in one of them). Each wave's ray follows from its own polarization: in a
    biaxial medium they lie on the cone of internal conical refraction.
    """
    import numpy as np

    def cvec(v):
        return np.array([complex(float(c.re[0]), float(c.im[0])) for c in v])

    Ef, Es = cvec(wf.E), cvec(ws.E)
    Hf, Hs = cvec(wf.H), cvec(ws.H)
    n = np.array([float(x[0]) for x in sol.normal]) * (1.0 if wf.side == "reflected" else -1.0)
    Es_list, Hs_list = [Ef, Es], [Hf, Hs]
    g = np.array([[np.dot(np.cross(Es_list[i], Hs_list[j].conj()), n) for j in range(2)] for i in range(2)])
    Q = 0.5 * (g.T + g.T.conj().T)
    amps = np.array([[complex(float(a.re[0]), float(a.im[0])) for a in w.amplitudes] for w in (wf, ws)])
    if stokes is None:
        J = np.array([[1.0]], dtype=complex) * scale
    else:
        S0, S1, S2, S3 = (float(x[0]) if hasattr(x, "__getitem__") else float(x) for x in stokes)
        J = 0.5 * np.array([[S0 + S1, S2 - 1j * S3], [S2 + 1j * S3, S0 - S1]])
    Cm = amps @ J @ amps.conj().T
    L = np.linalg.cholesky(Q)
    M = L.conj().T @ Cm @ L
    vals, W = np.linalg.eigh(0.5 * (M + M.conj().T))
    V = np.linalg.solve(L.conj().T, W)
    F_in = float(sol.incident_flux[0])
    k = cvec(wf.k)
    out = []
    for i in (1, 0):  # larger power first
        E = V[0, i] * Ef + V[1, i] * Es
        H = np.cross(k, E)
        S = np.real(np.cross(E, H.conj()))
        e = dict(entries[0])
        e["mode"] = entries[0]["mode"] if i == 1 else entries[1]["mode"]
        e["ray"] = (S / np.linalg.norm(S)).tolist()
        e["power"] = float(max(vals[i], 0.0) / F_in)
        C3 = np.outer(E, E.conj())
        tr = np.trace(C3).real
        e["coherency"] = [[[float((C3[a, b] / tr).real), float((C3[a, b] / tr).imag)] for b in range(3)]
                          for a in range(3)]
        out.append(e)
    return out


# ----------------------------------------------------------------------------- checked float32 solves


#: default bar of :func:`solve_checked` (a fifth of the local model's float32 energy bar, 1e-5)
CHECK_TOLERANCE = 2e-6


def solve_checked(P, incident: MediumArrays, transmitted: MediumArrays, normal, wave_normal, *,
                  outputs, e1=None, mode=None, settings: Settings | None = None,
                  tolerance: float = CHECK_TOLERANCE, report: dict | None = None):
    """``outputs(solve(...))`` with every lane whose powers fail energy conservation re-solved in float64.

    Why: float32 keeps the powers within ~1e-6 of summing to 1 for most lanes, but for incidence
    from inside a crystal two conditionings amplify its rounding past the 1e-5 bar in 2e-4..2e-3 of
    random cases (a partner wave near its cut-off, an incident ray near grazing; see
    docs/local-model.md). Energy conservation is a necessary condition of a correct solution and
    costs four powers to check, so each lane checks it: lanes off by more than ``tolerance`` (or not
    finite) are gathered, solved again in float64 from the same float32 inputs (axes
    re-orthonormalised in float64, so the float64 problem is one consistent medium), and their
    outputs replace the float32 ones. Lanes that pass keep their float32 results.

    ``outputs``: a function of a :class:`Solution` returning the arrays the caller needs (a
    Dr.Jit array or a tuple / list / dict of them, :class:`C` allowed); evaluated once per
    precision, so nothing else of the float32 solution is stored. Returns that structure, in
    ``P``'s types. For float64 ``P`` this is ``outputs(solve(...))``. ``report`` (a dict), if given,
    receives ``lanes`` and ``resolved_in_float64`` (how many lanes were re-solved).

    The check needs no Stokes vector: for isotropic incidence all four Stokes rows of the summed
    powers are checked ((1, 0, 0, 0) for any incident state).
    """
    settings = settings or Settings.for_precision(P)
    sol = solve(P, incident, transmitted, normal, wave_normal, e1=e1, mode=mode, settings=settings)
    out = outputs(sol)
    if P.name != "float32":
        if report is not None:
            report.update(lanes=dr.width(sol.incident_flux), resolved_in_float64=0)
        return out
    err = _energy_defect(sol)
    flag = sol.valid & ~(err <= tolerance)
    leaves = _leaves(out)
    dr.eval(flag, *leaves)
    idx = dr.compress(flag)
    n_bad = dr.width(idx)
    if report is not None:
        report.update(lanes=dr.width(flag), resolved_in_float64=n_bad)
    if n_bad == 0:
        return out
    from ...jit import precision

    P64 = precision("float64")
    g = lambda x: _gather64(P64, x, idx)  # noqa: E731
    A = _medium64(P64, incident, idx)
    B = _medium64(P64, transmitted, idx)
    N64 = tuple(g(c) for c in normal)
    s64 = tuple(g(c) for c in wave_normal)
    e164 = None if e1 is None else tuple(g(c) for c in e1)
    mode64 = mode if (mode is None or isinstance(mode, int)) else dr.gather(type(mode), mode, idx)
    sol64 = solve(P64, A, B, N64, s64, e1=e164, mode=mode64)
    out64 = outputs(sol64)
    # lane i of the full set is lane pos[i] of the re-solved set
    pos = dr.prefix_sum(dr.select(flag, P.UInt(1), P.UInt(0)))  # exclusive
    return _merge(out, out64, flag, pos)


def _energy_defect(sol: Solution):
    """max |(summed powers) − (1, 0, 0, 0)| over the Stokes rows (isotropic incidence) or |sum − 1|."""
    if sol.incident_isotropic:
        rows = [power_row(sol, w) for w in sol.waves]
        tot = [rows[0][j] + rows[1][j] + rows[2][j] + rows[3][j] for j in range(4)]
        err = dr.abs(tot[0] - 1)
        for j in (1, 2, 3):
            err = dr.maximum(err, dr.abs(tot[j]))
        # (NaN compares false: dr.maximum could drop it, so carry it explicitly)
        return dr.select(dr.isfinite(tot[0] + tot[1] + tot[2] + tot[3]), err, dr.inf)
    tot = power(sol, sol.waves[0]) + power(sol, sol.waves[1]) + power(sol, sol.waves[2]) + power(sol, sol.waves[3])
    return dr.abs(tot - 1)


def _gather64(P64, x, idx):
    """Lanes ``idx`` of a float32 (or width-1) array, as float64."""
    if isinstance(x, (int, float)) or dr.width(x) == 1:
        return P64.Float(x)
    return P64.Float(dr.gather(type(x), x, idx))


def _orthonormalize(axes):
    a = cm.normalize(axes[0])
    b = cm.normalize(cm.madd(axes[1], a, -cm.dot(axes[1], a)))
    c = cm.madd(axes[2], a, -cm.dot(axes[2], a))
    c = cm.normalize(cm.madd(c, b, -cm.dot(c, b)))
    return (a, b, c)


def _medium64(P64, med: MediumArrays, idx) -> MediumArrays:
    g = lambda x: _gather64(P64, x, idx)  # noqa: E731
    eta = tuple(g(e) for e in med.eta)
    axes = _orthonormalize(tuple(tuple(g(c) for c in a) for a in med.axes))
    iso = med.isotropic
    if not isinstance(iso, bool):
        iso = iso if dr.width(iso) == 1 else dr.gather(type(iso), iso, idx)
    return MediumArrays(eta, axes, iso, med.uniaxial)


def _leaves(tree):
    """The Dr.Jit arrays of an output structure (arrays, C, tuples, lists, dicts)."""
    if isinstance(tree, C):
        return [tree.re, tree.im]
    if isinstance(tree, (tuple, list)):
        return [x for t in tree for x in _leaves(t)]
    if isinstance(tree, dict):
        return [x for t in tree.values() for x in _leaves(t)]
    if isinstance(tree, (bool, int, float)) or tree is None:
        return []
    return [tree]


def _merge(a, b, flag, pos):
    """``a`` with the flagged lanes taken from ``b`` (``b``'s lane ``pos[i]`` for lane i)."""
    if isinstance(a, C):
        return C(_merge(a.re, b.re, flag, pos), _merge(a.im, b.im, flag, pos))
    if isinstance(a, (tuple, list)):
        return type(a)(_merge(x, y, flag, pos) for x, y in zip(a, b))
    if isinstance(a, dict):
        return {k: _merge(a[k], b[k], flag, pos) for k in a}
    if isinstance(a, (bool, int, float)) or a is None:
        return a
    T = type(a)
    bb = T(b) if type(b) is not T else b
    if dr.width(bb) == 1:
        return dr.select(flag, bb, a)
    return dr.select(flag, dr.gather(T, bb, pos, flag), a)
