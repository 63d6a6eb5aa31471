"""Mitsuba 3's own Fresnel equations served over the interface protocol.

``python -m crystalbox.verify.adapters.mitsuba_fresnel`` answers isotropic -> isotropic
requests with what Mitsuba computes (scalar_rgb variant, loaded by :func:`crystalbox.jit.mitsuba`):

* ``mi.fresnel_polarized(cos_theta_i, eta)``: the complex reflection amplitudes a_s, a_p on
  Mitsuba's s/p basis, cos_theta_t (0 under total internal reflection) and eta_ti;
* ``mi.reflect`` and ``mi.refract(wi, cos_theta_t, eta_ti)``: the outgoing directions, in
  Mitsuba's local frame (normal +z, wi pointing away from the surface).

Mitsuba's p amplitude is (n2 cos_i - n1 cos_t)/(n2 cos_i + n1 cos_t) (Born & Wolf's r_par),
whose p vectors are k x s for the incident and the reflected wave alike: the protocol's
own basis (s = normalize(normal x k)), so the reflected Jones matrix is diag(a_s, a_p) on
(s, p). Under total internal reflection Mitsuba's complex amplitudes carry the phase of the
opposite time convention to the protocol's exp(-i w t) (its a_s has a positive imaginary
part where Born & Wolf's r_s has a negative one): they are conjugated. Mitsuba gives no transmission amplitudes; the boundary conditions make them
t_s = 1 + a_s, t_p = eta_ti (1 + a_p) on (s, k_t x s), and the transmitted power is 1 - R,
as Mitsuba's dielectric BSDF splits energy. The incident Stokes vector, given on the
request's e1, is turned onto (s, p) first.

Everything Mitsuba computes is float32 (its Python variants are single precision); the
adapter converts in float64 around it and does not polish the results, so the suite sees
Mitsuba's own precision. Anisotropic media on either side get ``unsupported``; absorbing
media cannot be stated in protocol version 1.
"""
from __future__ import annotations

import sys

import numpy as np

from .common import Request, Unsupported, change_basis, iso_wave, jones_coherency, s_direction, serve

VARIANT = "scalar_rgb"


def _mitsuba():
    from ...jit import mitsuba

    return mitsuba(VARIANT)


def version() -> dict:
    import mitsuba as mi

    return {"model": "mitsuba-fresnel", "version": f"mitsuba {mi.__version__} ({VARIANT})"}


def _frame(normal, s):
    """Orthonormal (t, b, normal) with t = s: local x along s, local z the normal."""
    return np.array([s, np.cross(normal, s), normal])


def solve(r: Request) -> dict:
    if r.incident["kind"] != "isotropic" or r.transmitted["kind"] != "isotropic":
        raise Unsupported("mitsuba-fresnel answers isotropic -> isotropic interfaces only "
                          "(Mitsuba's Fresnel functions have no anisotropic media)")
    mi = _mitsuba()
    import drjit as dr

    n1, n2 = r.incident["n"][0], r.transmitted["n"][0]
    N, k = r.normal, r.k
    s = s_direction(N, k, r.e1)
    F = _frame(N, s)
    wi = F @ (-k)  # local, away from the surface, on the normal's side
    cos_i = float(wi[2])
    a_s, a_p, cos_t, eta_it, eta_ti = mi.fresnel_polarized(cos_i, dr.scalar.Complex2f(n2 / n1, 0.0))
    # Mitsuba's phases are those of fields exp(+i w t): under total internal reflection its amplitudes
    # are the complex conjugates of the protocol's (exp(-i w t), Born & Wolf §1.5.4); real ones agree
    a_s, a_p = complex(a_s[0], -a_s[1]), complex(a_p[0], -a_p[1])
    eta_ti = float(eta_ti[0])  # real for lossless media
    wi_m = mi.Vector3f(*(float(x) for x in wi))
    k_r = F.T @ np.array(mi.reflect(wi_m), dtype=float)

    # the incident wave on (s, p), p = k x s
    J_in = change_basis(jones_coherency(r.stokes / r.stokes[0]), [r.e1, np.cross(k, r.e1)], [s, np.cross(k, s)])
    T_r = np.diag([a_s, a_p])
    J_r = T_r @ J_in @ T_r.conj().T
    R = float(np.trace(J_r).real)
    waves = [iso_wave("reflected", k_r, n1, R, J_r, s)]
    tir = float(cos_t) == 0.0
    if not tir:
        k_t = F.T @ np.array(mi.refract(wi_m, float(cos_t), float(eta_ti)), dtype=float)
        T_t = np.diag([1 + a_s, eta_ti * (1 + a_p)])
        J_t = T_t @ J_in @ T_t.conj().T
        if np.trace(J_t).real == 0:  # both amplitudes rounded to 0 (grazing): the polarization of the limit
            J_t = J_in
        waves.append(iso_wave("transmitted", k_t, n2, 1.0 - R, J_t, s))
    return {"total_internal_reflection": tir, "waves": waves}


def main(argv=None) -> int:
    return serve(solve, version(), argv)


if __name__ == "__main__":
    sys.exit(main())
