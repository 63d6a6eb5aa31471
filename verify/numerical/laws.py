"""The laws checked on every answer of every case set (the ``all.*`` rows).

Whatever the case, a lossless interface's answers must be finite, complete and
energy-conserving, match phases along the interface (the generalized Snell's law), and
each wave must solve its medium's wave equation with its ray along the Poynting vector of
its own field (Born & Wolf §15.2). Their measures take a :class:`~crystalbox.verify.batch.Batch`.
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from .framework import Check, Context, m_energy


def u_finite(b):
    return (~b.finite).astype(float), b.ids


def u_answered(b):
    return (~b.answered).astype(float), b.ids


def u_energy(b):
    return m_energy(Context(b, {}))


def u_phase_matching(b):
    """Tangential wave vector conserved: n k_t (out) = n_in k_in,t (generalized Snell)."""
    N = b.normal[b.case]
    kt_in = (b.n_in[:, None] * cf.tangential(b.k_in, b.normal))[b.case]
    err = cf.norm(b.n[:, None] * cf.tangential(b.k, N) - kt_in) / b.n_in[b.case]
    return err, [b.ids[i] for i in b.case]


def u_eigenwave(b):
    err = cf.eigenwave_residual(b.wave_eps(), b.n, b.k, b.C)
    return err, [b.ids[i] for i in b.case]


def u_poynting(b):
    err = cf.norm(b.ray - cf.poynting_direction(b.k, b.C))
    return err, [b.ids[i] for i in b.case]


def u_sanity(b):
    """Unit vectors, sides, non-negative powers, valid coherencies, pure states in crystals,
    the TIR flag consistent with the waves listed."""
    N = b.normal[b.case]
    side = np.where(b.kind == 0, 1.0, -1.0)
    C = b.C
    tr = np.trace(C, axis1=1, axis2=2)
    herm = cf.norm((C - np.conj(np.swapaxes(C, 1, 2))).reshape(-1, 9))
    lam_min = np.linalg.eigvalsh((C + np.conj(np.swapaxes(C, 1, 2))) / 2)[:, 0] if len(C) else np.zeros(0)
    pure = np.where(b.wave_iso(), 0.0, 1 - cf.degree_of_polarization(C))
    err = np.maximum.reduce([
        np.abs(cf.norm(b.k) - 1), np.abs(cf.norm(b.ray) - 1),
        np.maximum(0.0, -side * cf.dot(b.ray, N)),  # reflected rays back into the incident medium
        np.maximum(0.0, -b.power), np.abs(tr - 1), herm, np.maximum(0.0, -lam_min), np.abs(pure),
        np.zeros(len(b.case))]) if len(b.case) else np.zeros(0)
    flag = np.where(b.answered, (b.tir != (b.count(1) == 0)).astype(float), 0.0)
    return np.concatenate([err, flag]), [b.ids[i] for i in b.case] + list(b.ids)


def u_stokes(b):
    """Waves in isotropic media: Stokes S0 = power, on e1 = normalize(N x k) (the incident e1 at normal
    incidence), and equal to the Stokes vector of the coherency on (e1, k x e1)."""
    sel = np.flatnonzero(b.wave_iso())
    if not len(sel):
        return np.zeros(0), []
    case = b.case[sel]
    k = b.k[sel]
    N = b.normal[case]
    v = np.cross(N, k)
    nv = cf.norm(v)
    inc_e1 = np.array([b.requests[i]["incident"].get("e1", [np.nan] * 3) for i in case], float)
    e1 = b.e1[sel]
    strict = nv >= 1e-3  # e1 = normalize(N x k), known to eps/|N x k|
    e1_s = v / np.where(nv > 0, nv, 1)[:, None]
    err_e1 = np.where(strict, cf.norm(e1 - e1_s), 0.0)
    # at normal incidence: the incident e1 (either sign, as the reflected basis flips)
    normal = (nv == 0) & ~np.isnan(inc_e1[:, 0])
    err_e1 = np.where(normal, np.minimum(cf.norm(e1 - inc_e1), cf.norm(e1 + inc_e1)), err_e1)
    # in between, or without an incident e1: any unit e1 across the wave (Stokes must match it)
    free = ~strict & ~normal
    err_e1 = np.where(free, np.maximum(np.abs(cf.norm(e1) - 1), np.abs(cf.dot(e1, k))), err_e1)
    S = b.stokes[sel]
    K = cf.on_basis(b.C[sel], e1, np.cross(k, e1))
    S_exp = cf.coherency2_to_stokes(K) * b.power[sel, None]
    err = np.maximum.reduce([err_e1, np.max(np.abs(S - S_exp), axis=1), np.abs(S[:, 0] - b.power[sel])])
    return err, [b.ids[i] for i in case]


UNIVERSAL = [
    Check("all.finite", "3 / hard", "no NaN or Inf in any answer", 0.0, u_finite),
    Check("all.answered", "protocol", "every valid request is answered (no error objects)", 0.0, u_answered),
    Check("all.energy", "energy", "every answer of the suite: powers sum to 1", 1e-12, u_energy),
    Check("all.phase_matching", "3.1 / 3.3", "every outgoing wave conserves the tangential wave vector "
          "n k_t = n_in k_in,t (Snell's law, generalized)", 1e-12, u_phase_matching),
    Check("all.eigenwave", "3.3", "every wave solves its medium's wave equation "
          "n^2 (E - k (k.E)) = epsilon E (index, wave normal and field agree)", 1e-12, u_eigenwave),
    Check("all.poynting", "3.3", "every ray is the Poynting direction Re(E x H*) of the wave's own field",
          1e-12, u_poynting),
    Check("all.sanity", "protocol", "unit vectors; reflected rays go back, transmitted rays forward; powers >= 0; "
          "unit-trace Hermitian positive coherencies, pure in crystals; TIR flag iff no transmitted wave",
          1e-12, u_sanity),
    Check("all.stokes", "protocol", "isotropic waves: Stokes vector on e1 = normalize(N x k) agrees with the "
          "coherency, S0 = power", 1e-12, u_stokes),
]
