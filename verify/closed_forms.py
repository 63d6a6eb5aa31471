"""Closed-form references for the numerical suite (NumPy, float64, vectorised over cases).

These are the *independent* values the suite compares a local model against. They are
textbook closed forms, written here from the formulas, never calls into the model:

* isotropic interfaces: Snell's law, the law of reflection and the Fresnel amplitude
  coefficients (Born & Wolf, *Principles of Optics*, §1.5.2, eqs. (20)-(21)), with the
  evanescent branch for total internal reflection (§1.5.4);
* uniaxial media: the ordinary wave obeys Snell's law with ``n_o``; the extraordinary
  wave's index surface ``k_perp^2/n_e^2 + k_par^2/n_o^2 = 1`` (Born & Wolf §15.3.3) with
  the ray along its gradient, ``tan theta_ray = (n_o/n_e)^2 tan theta_wave``;
* normal incidence on a uniaxial half-space: each eigenwave sees the admittance of its
  own phase index, ``T = 4 n / (1 + n)^2``;
* any non-magnetic lossless medium: the wave equation ``n^2 (E - k (k.E)) = epsilon E``
  (Born & Wolf §15.2, eq. (9)) and the Poynting vector of a plane wave,
  ``S ~ Re(E x (k x E*)) = k |E|^2 - Re(E* (k.E))``, which turn a reported
  (wave normal, index, coherency, ray) into residuals that must vanish;
* biaxial media: binormals at ``tan^2 V_z = (n_a^-2 - n_b^-2)/(n_b^-2 - n_g^-2)`` from z
  in the xz plane (Born & Wolf ch. 15).

Conventions follow docs/interface-protocol.md: the interface normal ``N`` points into the
incident medium; the s direction is ``normalize(N x k)``; every wave's p direction is
``k x s``; Stokes vectors on (e1, e2 = k x e1) with time dependence ``exp(-i w t)``.
"""
from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------------- vectors


def dot(a, b):
    return np.sum(np.asarray(a) * np.asarray(b), axis=-1)


def norm(a):
    return np.linalg.norm(a, axis=-1)


def unit(a):
    a = np.asarray(a, dtype=float)
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def tangential(v, normal):
    """Component of ``v`` in the interface plane."""
    return v - dot(v, normal)[..., None] * normal


def angle_between(a, b):
    """Angle (rad) between unit vectors, accurate for tiny and near-pi angles (atan2 form)."""
    return np.arctan2(norm(np.cross(a, b)), dot(a, b))


def rotate(v, axis, angle):
    """Rodrigues rotation of ``v`` by ``angle`` (rad) about unit ``axis`` (broadcasting)."""
    axis = unit(axis)
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return v * c + np.cross(axis, v) * s + axis * dot(axis, v)[..., None] * (1 - c)


def perpendicular(v):
    """Some unit vector perpendicular to each ``v``."""
    v = np.asarray(v, dtype=float)
    ref = np.where(np.abs(v[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    return unit(np.cross(v, ref))


def random_unit(rng, size):
    return unit(rng.normal(size=(size, 3)))


def random_rotation(rng, size):
    """Uniformly random proper rotations, as (size, 3, 3) matrices whose rows are axes."""
    q, r = np.linalg.qr(rng.normal(size=(size, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[:, None, :]
    det = np.linalg.det(q)
    q[det < 0, :, 2] *= -1
    return np.swapaxes(q, -1, -2)


# ----------------------------------------------------------------------------- media


def epsilon_of(medium: dict) -> np.ndarray:
    """Relative permittivity tensor in the world frame of a protocol medium object."""
    t = medium["type"]
    if t == "isotropic":
        return medium["n"] ** 2 * np.eye(3)
    if t == "uniaxial":
        c = unit(medium["optic_axis"])
        n_o, n_e = medium["n_o"], medium["n_e"]
        return n_o**2 * np.eye(3) + (n_e**2 - n_o**2) * np.outer(c, c)
    if t == "biaxial":
        axes = np.array([unit(a) for a in medium["axes"]])
        return axes.T @ np.diag(np.asarray(medium["n"], dtype=float) ** 2) @ axes
    if t == "tensor":
        return np.asarray(medium["epsilon"], dtype=float)
    raise ValueError(f"unknown medium type {t!r}")


def phase_indices(epsilon, wave_normal):
    """(n_slow, n_fast) of the two eigenwaves along ``wave_normal`` (Fresnel's equation).

    ``1/n^2`` are the non-zero eigenvalues of ``P eta P`` with ``eta = epsilon^-1`` and
    ``P = I - k k^T`` (Born & Wolf §15.2.3). Vectorised over leading axes.
    """
    k = unit(wave_normal)
    eta = np.linalg.inv(epsilon)
    P = np.eye(3) - k[..., :, None] * k[..., None, :]
    w = np.linalg.eigvalsh(P @ eta @ P)  # ascending: 0, 1/n_slow^2, 1/n_fast^2
    return 1 / np.sqrt(w[..., 1]), 1 / np.sqrt(w[..., 2])


def binormals(n_alpha, n_beta, n_gamma, axes):
    """The two binormals (optic axes of wave normals) of a biaxial medium, world frame."""
    ea, eb, eg = n_alpha**-2, n_beta**-2, n_gamma**-2
    V = np.arctan2(np.sqrt(ea - eb), np.sqrt(eb - eg))
    x, z = np.asarray(axes[0], float), np.asarray(axes[2], float)
    return np.array([np.cos(V) * z + np.sin(V) * x, np.cos(V) * z - np.sin(V) * x])


def optic_axes_of(medium: dict) -> np.ndarray:
    """Optic axes (binormals) of a protocol medium as rows; none for isotropic."""
    t = medium["type"]
    if t == "uniaxial":
        return unit(np.asarray(medium["optic_axis"], float))[None]
    if t == "biaxial":
        return binormals(*medium["n"], np.asarray(medium["axes"], float))
    if t == "tensor":
        w, v = np.linalg.eigh(np.asarray(medium["epsilon"], float))
        n = np.sqrt(w)
        if np.isclose(n[0], n[1], rtol=0, atol=1e-14) or np.isclose(n[1], n[2], rtol=0, atol=1e-14):
            if np.isclose(n[0], n[2], rtol=0, atol=1e-14):
                return np.zeros((0, 3))
            return v[:, [2 if np.isclose(n[0], n[1], rtol=0, atol=1e-14) else 0]].T
        return binormals(n[0], n[1], n[2], v.T)
    return np.zeros((0, 3))


# ----------------------------------------------------------------------------- polarization algebra


def stokes_to_coherency2(stokes):
    """2x2 coherency J_ij = <E_i E_j*> on (e1, e2) from [S0, S1, S2, S3] (protocol convention)."""
    S = np.asarray(stokes, dtype=float)
    J = np.empty(S.shape[:-1] + (2, 2), dtype=complex)
    J[..., 0, 0] = (S[..., 0] + S[..., 1]) / 2
    J[..., 1, 1] = (S[..., 0] - S[..., 1]) / 2
    J[..., 0, 1] = (S[..., 2] - 1j * S[..., 3]) / 2
    J[..., 1, 0] = (S[..., 2] + 1j * S[..., 3]) / 2
    return J


def coherency2_to_stokes(J):
    """Inverse of :func:`stokes_to_coherency2`: S2 = 2 Re(E1* E2), S3 = 2 Im(E1* E2)."""
    return np.stack([(J[..., 0, 0] + J[..., 1, 1]).real, (J[..., 0, 0] - J[..., 1, 1]).real,
                     2 * J[..., 1, 0].real, 2 * J[..., 1, 0].imag], axis=-1)


def to_world(J, b1, b2):
    """World-frame 3x3 coherency of a 2x2 coherency on real basis vectors b1, b2."""
    B = np.stack([b1, b2], axis=-1)  # (..., 3, 2)
    return B @ J @ np.swapaxes(B, -1, -2)


def on_basis(C, b1, b2):
    """2x2 coherency on real basis (b1, b2) of a 3x3 world coherency."""
    B = np.stack([b1, b2], axis=-1)
    return np.swapaxes(B, -1, -2) @ C @ B


def degree_of_polarization(C):
    """DOP of a transverse field from its 3x3 coherency: sqrt(2 tr C^2 / (tr C)^2 - 1)."""
    tr = np.trace(C, axis1=-2, axis2=-1).real
    tr2 = np.trace(C @ C, axis1=-2, axis2=-1).real
    return np.sqrt(np.clip(2 * tr2 / tr**2 - 1, 0, None))


def circularity(C, wave_normal):
    """|S3|/S0 of a transverse field, basis-free: k . Im(E* x E) / tr C."""
    k = np.asarray(wave_normal, float)
    v = np.stack([C[..., 2, 1] - C[..., 1, 2], C[..., 0, 2] - C[..., 2, 0],
                  C[..., 1, 0] - C[..., 0, 1]], axis=-1).imag
    return np.abs(dot(k, v)) / np.trace(C, axis1=-2, axis2=-1).real


# ----------------------------------------------------------------------------- isotropic interface


def cos_transmitted(n1, n2, cos_i):
    """cos of the refraction angle, complex: +i kappa under total internal reflection.

    cos^2 t = (n2^2 - n1^2 + n1^2 cos^2 i) / n2^2 (Snell's law, written to stay accurate
    at grazing incidence). The evanescent root +i kappa decays away from the interface
    for fields ``exp(i(k.r - w t))`` (Born & Wolf §1.5.4).
    """
    n1, n2, cos_i = np.broadcast_arrays(np.asarray(n1, float), np.asarray(n2, float),
                                        np.asarray(cos_i, float))
    c2 = ((n2 - n1) * (n2 + n1) + (n1 * cos_i) ** 2) / n2**2
    return np.where(c2 >= 0, np.sqrt(np.abs(c2)) + 0j, 1j * np.sqrt(np.abs(c2)))


def fresnel(n1, n2, cos_i):
    """Fresnel amplitude coefficients (r_s, r_p, t_s, t_p, cos_t), Born & Wolf §1.5.2.

    With the p direction ``k x s`` for every wave:
    r_s = (n1 ci - n2 ct)/(n1 ci + n2 ct),  t_s = 2 n1 ci/(n1 ci + n2 ct),
    r_p = (n2 ci - n1 ct)/(n2 ci + n1 ct),  t_p = 2 n1 ci/(n2 ci + n1 ct).
    """
    ct = cos_transmitted(n1, n2, cos_i)
    a, b = n1 * cos_i, n2 * ct
    c, d = n2 * cos_i, n1 * ct
    return (a - b) / (a + b), (c - d) / (c + d), 2 * a / (a + b), 2 * a / (c + d), ct


def fresnel_powers(n1, n2, cos_i):
    """(R_s, R_p, T_s, T_p): power fractions across the interface, T = Re(n2 ct)/(n1 ci) |t|^2."""
    rs, rp, ts, tp, ct = fresnel(n1, n2, cos_i)
    f = (n2 * ct).real / (n1 * np.asarray(cos_i, float))
    return np.abs(rs) ** 2, np.abs(rp) ** 2, f * np.abs(ts) ** 2, f * np.abs(tp) ** 2


def brewster_angle(n1, n2):
    """theta_B = arctan(n2/n1) for light going from n1 into n2."""
    return np.arctan2(n2, n1)


def critical_angle(n1, n2):
    """theta_c = arcsin(n2/n1), n1 > n2."""
    return np.arcsin(n2 / n1)


def isotropic_interface(n1, n2, normal, wave_normal, stokes, e1):
    """Every outgoing wave of an isotropic-isotropic interface, from the closed forms.

    Returns a dict of arrays over cases: ``s`` (the s direction, or e1 at normal
    incidence), ``k_r``, ``k_t`` (NaN under TIR), ``tir`` (bool), ``power_r``,
    ``power_t``, ``C_r``, ``C_t`` (unit-trace world coherencies), ``stokes_r``,
    ``stokes_t`` (on the protocol's bases, S0 = power).
    """
    N = unit(normal)
    k = unit(wave_normal)
    e1 = unit(e1)
    n1 = np.asarray(n1, float) * np.ones(len(k))
    n2 = np.asarray(n2, float) * np.ones(len(k))
    cos_i = -dot(k, N)
    sxk = np.cross(N, k)
    sin_i = norm(sxk)
    s = np.where((sin_i > 0)[:, None], sxk / np.where(sin_i > 0, sin_i, 1)[:, None], e1)
    e2 = np.cross(k, e1)
    J_in = stokes_to_coherency2(stokes)
    C_in = to_world(J_in, e1, e2)
    p_in = np.cross(k, s)
    M = on_basis(C_in, s, p_in)  # incident coherency on (s, p)
    rs, rp, ts, tp, ct = fresnel(n1, n2, cos_i)
    k_r = k + 2 * cos_i[:, None] * N
    p_r = np.cross(k_r, s)
    R = np.zeros(M.shape, complex)
    R[:, 0, 0], R[:, 1, 1] = rs, rp
    K_r = R @ M @ np.conj(np.swapaxes(R, -1, -2))
    tir = ct.real == 0
    k_t = (n1 / n2)[:, None] * tangential(k, N) - ct.real[:, None] * N
    k_t[tir] = np.nan
    p_t = np.cross(k_t, s)
    T = np.zeros(M.shape, complex)
    T[:, 0, 0], T[:, 1, 1] = ts, tp
    K_t = T @ M @ np.conj(np.swapaxes(T, -1, -2))
    f = (n2 * ct).real / (n1 * cos_i)
    power_r = np.trace(K_r, axis1=1, axis2=2).real / np.trace(M, axis1=1, axis2=2).real
    power_t = f * np.trace(K_t, axis1=1, axis2=2).real / np.trace(M, axis1=1, axis2=2).real
    with np.errstate(invalid="ignore", divide="ignore"):
        C_r = to_world(K_r, s, p_r)
        C_r = C_r / np.trace(C_r, axis1=1, axis2=2).real[:, None, None]
        C_t = to_world(K_t, s, p_t)
        C_t = C_t / np.trace(C_t, axis1=1, axis2=2).real[:, None, None]
        stokes_r = coherency2_to_stokes(K_r) / np.trace(K_r, axis1=1, axis2=2).real[:, None]
        stokes_t = coherency2_to_stokes(K_t) / np.trace(K_t, axis1=1, axis2=2).real[:, None]
    return dict(s=s, k_r=k_r, k_t=k_t, tir=tir, power_r=power_r, power_t=power_t, C_r=C_r,
                C_t=C_t, stokes_r=stokes_r * power_r[:, None], stokes_t=stokes_t * power_t[:, None],
                p_r=p_r, p_t=p_t, cos_t=ct)


# ----------------------------------------------------------------------------- uniaxial media


def extraordinary_index(n_o, n_e, cos_axis):
    """Phase index of the e-wave at angle theta from the optic axis:
    1/n^2 = cos^2 theta / n_o^2 + sin^2 theta / n_e^2 (Born & Wolf §15.3.3)."""
    c2 = np.asarray(cos_axis, float) ** 2
    return 1 / np.sqrt(c2 / n_o**2 + (1 - c2) / n_e**2)


def walkoff_ray_angle(n_o, n_e, theta_wave):
    """Ray angle from the optic axis: tan theta_ray = (n_o/n_e)^2 tan theta_wave."""
    return np.arctan2((n_o / n_e) ** 2 * np.sin(theta_wave), np.cos(theta_wave))


def extraordinary_ray(k_vec, optic_axis, n_o, n_e):
    """Unit ray direction of an e-wave with wave vector ``k_vec`` (units of k0):
    the gradient of k_perp^2/n_e^2 + k_par^2/n_o^2, i.e. k/n_e^2 + (1/n_o^2 - 1/n_e^2)(k.c)c."""
    c = unit(optic_axis)
    no2, ne2 = np.asarray(n_o, float) ** 2, np.asarray(n_e, float) ** 2
    return unit(k_vec / ne2[..., None] + ((1 / no2 - 1 / ne2) * dot(k_vec, c))[..., None] * c)


def uniaxial_waves(k_tangential, into, optic_axis, n_o, n_e):
    """The o and e waves of a uniaxial medium with a given tangential wave vector.

    ``k_tangential``: tangential wave vector in units of k0 (n_inc times the tangential
    part of the incident unit wave normal); ``into``: unit normal pointing into the
    medium on the side where the waves travel (their rays have ``ray . into > 0``).
    Returns dict with ``k_o``, ``n_o``, ``ray_o`` and ``k_e``, ``n_e``, ``ray_e`` (unit
    wave normals, phase indices, unit rays; NaN where the wave is evanescent).

    o-wave: ``k = a + q b`` with ``q = sqrt(n_o^2 - |a|^2)`` (Snell with n_o).
    e-wave: ``(|k|^2 - (k.c)^2)/n_e^2 + (k.c)^2/n_o^2 = 1`` is a quadratic in q; of its
    two roots the one whose ray (gradient) points along ``into``.
    """
    a = np.asarray(k_tangential, float)
    b = unit(into)
    c = unit(optic_axis)
    n_o = np.asarray(n_o, float)
    n_e = np.asarray(n_e, float)
    a2 = dot(a, a)
    with np.errstate(invalid="ignore"):
        q_o = np.sqrt(n_o**2 - a2)
    kvec_o = a + q_o[..., None] * b
    D = 1 / n_o**2 - 1 / n_e**2
    ac, bc = dot(a, c), dot(b, c)
    A = 1 / n_e**2 + D * bc**2
    B = 2 * D * ac * bc
    Cq = a2 / n_e**2 + D * ac**2 - 1
    disc = B**2 - 4 * A * Cq
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(disc)
        # numerically stable pair of roots
        t = -0.5 * (B + np.copysign(sq, B))
        r1, r2 = t / A, Cq / t
        r2 = np.where(t == 0, -r1, r2)
    kv1, kv2 = a + r1[..., None] * b, a + r2[..., None] * b
    ray1, ray2 = extraordinary_ray(kv1, c, n_o, n_e), extraordinary_ray(kv2, c, n_o, n_e)
    first = (dot(ray1, b) > 0)[..., None]
    kvec_e = np.where(first, kv1, kv2)
    ray_e = np.where(first, ray1, ray2)
    return dict(k_o=unit(kvec_o), n_o=norm(kvec_o), ray_o=unit(kvec_o),
                k_e=unit(kvec_e), n_e=norm(kvec_e), ray_e=ray_e)


def normal_incidence_uniaxial(n1, n_o, n_e, cos_axis):
    """Power fractions at normal incidence from index n1 onto a uniaxial half-space.

    Each eigenwave propagates along the normal with its own phase index n (n_o, or the
    e index at the axis angle), and its tangential E and H are related by n, so
    R = ((n1 - n)/(n1 + n))^2 and T = 4 n1 n/(n1 + n)^2.
    Returns (R_o, T_o, R_e, T_e, n_theta).
    """
    n_th = extraordinary_index(n_o, n_e, cos_axis)
    out = []
    for n in (n_o, n_th):
        out += [((n1 - n) / (n1 + n)) ** 2, 4 * n1 * n / (n1 + n) ** 2]
    return (*out, n_th)


# ----------------------------------------------------------------------------- residuals


def eigenwave_residual(epsilon, n, wave_normal, C):
    """Relative residual of the wave equation for a reported wave.

    With ``M = epsilon - n^2 (I - k k^T)``, a field E of the eigenwave satisfies M E = 0
    (Born & Wolf §15.2, eq. (9)); for the coherency C = <E E^H> (a sum of such terms for
    partially polarized light) that is ``M C = 0``. Returned: ``||M C||_F / ||epsilon C||_F``,
    linear in the field error (a quadratic form such as tr(M C M) would only resolve
    sqrt(eps)). For an isotropic medium it measures the longitudinal part of E.
    """
    k = unit(wave_normal)
    n = np.asarray(n, float)
    M = epsilon - (n**2)[..., None, None] * (np.eye(3) - k[..., :, None] * k[..., None, :])
    num = np.linalg.norm(M @ C, axis=(-2, -1))
    den = np.linalg.norm(epsilon @ C, axis=(-2, -1))
    return num / den


def poynting_direction(wave_normal, C):
    """Unit time-averaged Poynting direction of a plane wave with coherency C (non-magnetic):
    S ~ Re(E x (k x E*)) = k tr C - Re(C) k."""
    k = unit(wave_normal)
    tr = np.trace(C, axis1=-2, axis2=-1).real
    return unit(k * tr[..., None] - np.einsum("...ij,...j->...i", C.real, k))


def eigenwave_ray(epsilon, wave_normal, n):
    """Ray direction of the eigenwave with phase index ``n`` along ``wave_normal``: the null
    vector E of ``M = epsilon - n^2 (I - k k^T)`` and its Poynting direction. Used only to
    keep generated requests physical (an incident wave's energy must flow towards the interface)."""
    k = unit(wave_normal)
    M = epsilon - n**2 * (np.eye(3) - np.outer(k, k))
    w, v = np.linalg.eigh(M)
    E = v[:, np.argmin(np.abs(w))]
    return poynting_direction(k, np.outer(E, E).astype(complex))
