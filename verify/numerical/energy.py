"""Energy conservation over random lossless interfaces.

The powers of all outgoing waves must sum to 1 for any lossless, non-magnetic interface:
isotropic, uniaxial, biaxial and tensor media on either side, twins of one crystal, wave
normals near optic axes and binormals, grazing incidence. The set is built in chunks of
:attr:`~.framework.Config.chunk` cases, each from its own seed, so its size does not change
the cases it starts with.
"""
from __future__ import annotations

import math

import numpy as np

from .. import closed_forms as cf
from .cases import ANISO, iso, physical_incidence, random_medium, random_stokes, request, rotate_away, tensor
from .framework import CaseSet, Check, m_energy


def random_case(rng, rid):
    """One random lossless interface case (see :data:`ENERGY` for the mix)."""
    pair = rng.choice(["iso-aniso", "aniso-iso", "aniso-aniso", "twin", "iso-iso"], p=[.3, .3, .2, .1, .1])
    kin = rng.choice(ANISO) if pair in ("aniso-iso", "aniso-aniso", "twin") else "isotropic"
    kout = "isotropic" if pair in ("aniso-iso", "iso-iso") else rng.choice(ANISO)
    m_in = random_medium(rng, kin)
    if pair == "twin":  # the same crystal on both sides, rotated (a twin or grain boundary)
        m_out = random_medium(rng, kin)
        for key in ("n", "n_o", "n_e"):
            if key in m_in:
                m_out[key] = m_in[key]
        if kin == "tensor":
            R = cf.random_rotation(rng, 1)[0]
            m_out = tensor(R @ np.asarray(m_in["epsilon"]) @ R.T)
    else:
        m_out = random_medium(rng, kout)
    if pair == "aniso-iso" and rng.uniform() < 0.5:  # often a crystal-vacuum face from inside
        m_out = iso(1.0)
    u = rng.uniform()
    N = cf.random_unit(rng, 1)[0]
    if u < 0.2 and kin != "isotropic":  # wave normal 1e-9..1e-3 rad from an optic axis / binormal
        axes = cf.optic_axes_of(m_in)
        k = rotate_away(rng, axes[rng.integers(len(axes))] * rng.choice([-1, 1]), 10 ** rng.uniform(-9, -3))
        if np.dot(k, N) > 0:
            N = -N
        if abs(np.dot(k, N)) < 1e-3:
            N = cf.unit(N - 0.5 * k)
    elif u < 0.3 and kout != "isotropic":  # transmitted wave normal near an axis (normal incidence)
        axes = cf.optic_axes_of(m_out)
        N = -rotate_away(rng, axes[rng.integers(len(axes))] * rng.choice([-1, 1]), 10 ** rng.uniform(-9, -3))
        k = -N
        if len(axes) == 0:
            k = cf.unit(-N + 0.3 * cf.random_unit(rng, 1)[0])
    else:
        if u < 0.4:  # grazing
            cos_i = 10 ** rng.uniform(-9, -3)
        else:
            cos_i = rng.uniform(1e-3, 1.0)
        t = cf.unit(np.cross(N, cf.random_unit(rng, 1)[0]))
        k = cf.unit(math.sqrt(max(0.0, 1 - cos_i**2)) * t - cos_i * N)
    if kin == "isotropic":
        e1 = cf.unit(np.cross(k, cf.random_unit(rng, 1)[0]))
        return request(rid, N, m_in, m_out, k, stokes=random_stokes(rng, 1)[0], e1=e1)
    modes = ["slow", "fast"] + (["o", "e"] if kin == "uniaxial" else [])
    mode = str(rng.choice(modes))
    for _ in range(100):  # the incident energy must flow towards the interface
        if physical_incidence(m_in, N, k, mode):
            break
        N = cf.random_unit(rng, 1)[0]
    return request(rid, N, m_in, m_out, k, mode=mode)


def energy_chunks(cfg):
    return max(1, math.ceil(cfg.cases / cfg.chunk))


def build_energy(rng, cfg, chunk=0):
    start = chunk * cfg.chunk
    size = min(cfg.chunk, cfg.cases - start)
    return [random_case(rng, f"energy-{start + i:07d}") for i in range(size)], {}


ENERGY = CaseSet("energy-random", build_energy, [
    Check("energy.random", "energy", "powers of all outgoing waves sum to 1 over random lossless cases: "
          "isotropic, uniaxial, biaxial and tensor media; vacuum-crystal, crystal-vacuum (internal reflection, "
          "TIR), crystal-crystal and twins; 20% near an optic axis or binormal, 10% grazing", 1e-12, m_energy),
], chunks=energy_chunks)
