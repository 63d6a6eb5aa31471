"""The tracer's reciprocal transfers (docs/renderer.md) against direct forward solves.

Backward tracing solves the time-reversed problem (the camera-side wave as incident)
and uses the reciprocal relations of the tracer: a physical mode leaving a crystal has
Stokes ``2 Delta w`` where ``w`` is the power row of the reversed entry, light entering
a mode has power row ``(1/2) Delta s`` where ``s`` is the reversed exit's Stokes, and an
isotropic transfer ``T`` reverses to ``Delta T^T Delta`` (Delta = diag(1, 1, -1, 1)).
Here the local model is also solved *forward* for the physical problem, and the two
must agree (an independent computation: different incident waves, media swapped).
"""
from __future__ import annotations

import numpy as np
import pytest

import crystalbox  # noqa: F401

DELTA = np.diag([1.0, 1.0, -1.0, 1.0])


def _arr(P, x):
    return P.Float(np.asarray(x, float))


def _vec(P, V):
    return tuple(_arr(P, V[:, i]) for i in range(3))


def _np(v):
    return np.stack([np.asarray(c, float) for c in v], axis=-1)


def _rotate_stokes(S, e1_from, e1_to, k):
    """Stokes (..., 4) on (e1_from, k x e1_from) re-expressed on (e1_to, k x e1_to)."""
    e2_to = np.cross(k, e1_to)
    c = np.einsum("ij,ij->i", e1_from, e1_to)
    s = np.einsum("ij,ij->i", e1_from, e2_to)
    psi = np.arctan2(s, c)  # angle of e1_from measured in the target basis
    c2, s2 = np.cos(2 * psi), np.sin(2 * psi)
    out = S.copy()
    out[..., 1] = S[..., 1] * c2 - S[..., 2] * s2
    out[..., 2] = S[..., 1] * s2 + S[..., 2] * c2
    return out


def _setup(n_lanes=16, seed=5):
    from crystalbox.jit import precision
    from crystalbox.renderer import localmodel as itf
    from crystalbox.optics import axes_from_optic_axis, rotation_matrix

    P = precision("float64")
    rng = np.random.default_rng(seed)
    N = np.tile([0.0, 0.0, 1.0], (n_lanes, 1))  # into the air (incident side of the entry)
    theta = rng.uniform(0.05, 1.2, n_lanes)
    phi = rng.uniform(0, 2 * np.pi, n_lanes)
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)], 1)
    e1 = np.cross(d, rng.normal(size=(n_lanes, 3)))
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    A = rotation_matrix((0.3, -0.5, 0.8), 50.0) @ axes_from_optic_axis((0.2, 0.4, 0.9)).T
    # calcite at 589.3 nm, ascending indices: n_e (along c) < n_o
    c_axis = A[:, 2]
    others = (A[:, 0], A[:, 1])
    air = itf.medium(P, (1.0, 1.0, 1.0), isotropic=True)
    cal = itf.medium(P, (1.48613, 1.65834, 1.65834), axes=(tuple(c_axis), tuple(others[0]),
                                                           tuple(others[1])), isotropic=False)
    return P, itf, air, cal, N, d, e1


def test_mode_exit_stokes_is_twice_delta_power_row():
    P, itf, air, cal, N, d, e1 = _setup()
    rev = itf.solve(P, air, cal, _vec(P, N), _vec(P, d), e1=_vec(P, e1))
    for slot, sigma in (("fast", +1), ("slow", -1)):
        wave = rev.wave("transmitted", slot)
        w = np.stack([np.asarray(x, float) for x in itf.power_row(rev, wave)], -1)
        t = _np(wave.wave_normal)
        # the physical problem: the mode travels back towards the interface (-t) and exits
        fwd = itf.solve(P, cal, air, _vec(P, -N), _vec(P, -t), mode=sigma)
        s_t = np.stack([np.asarray(x, float) for x in itf.mode_stokes_out(fwd, "transmitted")], -1)
        k_out = _np(fwd.wave("transmitted", "fast").wave_normal)
        np.testing.assert_allclose(k_out, -d, atol=1e-9)  # it leaves along the camera ray
        s_t = _rotate_stokes(s_t, _np(fwd.s_direction), e1, -d)
        np.testing.assert_allclose(s_t, 2 * w @ DELTA, atol=1e-9)


def test_mode_entry_power_row_is_half_delta_exit_stokes():
    P, itf, air, cal, N, d, e1 = _setup(seed=9)
    # a backward path inside the crystal: mode sigma with wave normal k hits the face
    first = itf.solve(P, air, cal, _vec(P, N), _vec(P, d), e1=_vec(P, e1))
    for slot, sigma in (("fast", +1), ("slow", -1)):
        k = -_np(first.wave("transmitted", slot).wave_normal)  # travelling back up
        rev = itf.solve(P, cal, air, _vec(P, -N), _vec(P, k), mode=sigma)
        s = np.stack([np.asarray(x, float) for x in itf.mode_stokes_out(rev, "transmitted")], -1)
        e1_t = _np(rev.s_direction)
        t = _np(rev.wave("transmitted", "fast").wave_normal)
        # physical: light in air along -t enters the crystal into the same mode along -k
        fwd = itf.solve(P, air, cal, _vec(P, N), _vec(P, -t), e1=_vec(P, e1_t))
        w = np.stack([np.asarray(x, float) for x in itf.power_row(fwd, fwd.wave("transmitted", slot))], -1)
        np.testing.assert_allclose(w, 0.5 * s @ DELTA, atol=1e-9)


@pytest.mark.parametrize("side", ["reflected", "transmitted"])
def test_isotropic_transfer_reverses_to_delta_transpose_delta(side):
    from crystalbox.jit import precision
    from crystalbox.renderer import localmodel as itf

    P = precision("float64")
    _, _, air, _, N, d, e1 = _setup(seed=3)
    glass = itf.medium(P, (1.5, 1.5, 1.5), isotropic=True)
    rev = itf.solve(P, air, glass, _vec(P, N), _vec(P, d), e1=_vec(P, e1))
    T = np.stack([np.stack([np.asarray(x, float) for x in row], -1)
                  for row in itf.iso_mueller(rev, side)], -2)  # (lanes, 4, 4)
    k_j = _np(rev.wave(side, "fast").wave_normal)
    e1_j = _np(rev.s_direction)
    if side == "reflected":
        fwd = itf.solve(P, air, glass, _vec(P, N), _vec(P, -k_j), e1=_vec(P, e1_j))
    else:
        fwd = itf.solve(P, glass, air, _vec(P, -N), _vec(P, -k_j), e1=_vec(P, e1_j))
    F = np.stack([np.stack([np.asarray(x, float) for x in row], -1)
                  for row in itf.iso_mueller(fwd, side)], -2)
    # express the forward output on the camera-side basis (e1, (-d) x e1)
    e1_out = _np(fwd.s_direction)
    cols = [_rotate_stokes(F[:, :, c], e1_out, e1, -d) for c in range(4)]
    F = np.stack(cols, -1)
    expected = DELTA @ np.transpose(T, (0, 2, 1)) @ DELTA
    np.testing.assert_allclose(F, expected, atol=1e-9)
