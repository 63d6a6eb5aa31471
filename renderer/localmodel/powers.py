"""Powers and polarization transfer of a :class:`~.boundary.Solution`.

Powers are normal energy fluxes relative to the incident one: ``|a|² · flux_ratio`` for a wave's
amplitude ``a``, plus its share of the cross terms (with the other wave of its side, with the
incident wave, and those of an evanescent partner it takes). For isotropic incidence the amplitudes
are per incident basis state (``e1``, ``e2 = wave_normal × e1``), and the incident light is a Stokes
vector on that basis; for anisotropic incidence they are for the one incident mode, of unit power.
:func:`power`, :func:`power_row` (linear in the incident Stokes vector), :func:`iso_jones`,
:func:`iso_stokes`, :func:`iso_mueller` and :func:`mode_stokes_out` turn them into what the renderer
and the protocol need; :func:`degenerate_rebasis` is the protocol's choice of eigenwaves at an exactly
degenerate wave normal.
"""
from __future__ import annotations

import drjit as dr

from .boundary import Solution
from .cmath import C
from .waves import Wave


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
