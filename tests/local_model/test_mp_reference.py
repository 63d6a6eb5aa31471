"""The local model against an independent 40-digit solver (tests/local_model/mp_reference.py).

The reference finds all four roots of each medium's Booker quartic and sorts them by the direction
of energy flow; the local model solves each index-surface sheet on its own (see the module
docstring of crystalbox.renderer.interface). They share no code. Compared: the reflected and
transmitted power fractions (cross terms of each side's pair included) and the normal components
q of the outgoing waves, in float64.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from lm_cases import ARAGONITE, BIAXIAL, CALCITE_589, downward_directions, f64, random_rotations, solve_np
import mp_reference

AIR = (1.0, 1.0, 1.0)
I3 = np.eye(3).tolist()

#: cases the local model once got wrong (inputs: wave normal, incident axes, transmitted axes)
REGRESSIONS = [
    # (1.3,1.4,1.5) slow wave, total internal reflection near a conical point: G = F/(q - q_in)
    # is not monotone there and Newton with a substitute slope crawled (reflected R was 7.4)
    ("biaxial slow -> air, R was 7.4", BIAXIAL, AIR, -1,
     [-0.7818710691765249, 0.6178313521729393, -0.08343890853142148],
     [[-0.8878617978228136, 0.06318111370418428, 0.45575165917190086],
      [-0.4337620058667715, -0.4453202995180148, -0.7832881673455949],
      [0.15346644660405884, -0.8931393943323096, 0.4227884483502816]], I3),
    ("biaxial slow -> air, R was 1 + 2.4e-5", BIAXIAL, AIR, -1,
     [0.3815971785310728, 0.904665634208485, -0.18964093339594187],
     [[0.8156390361572465, 0.4486565787929585, -0.3652947262174416],
      [0.4869599113723643, -0.1914227883299382, 0.8521897446133757],
      [0.3124148002459181, -0.8729631094231813, -0.3746096664176106]], I3),
    # calcite's evanescent pair came from the Booker quartic (q off by 3e-10) instead of the
    # exact quadratic sheets
    ("aragonite slow -> calcite, R was 1 + 3e-10", ARAGONITE, CALCITE_589, -1,
     [-0.016405846704747058, -0.986830604982098, -0.16092297929309846],
     [[0.4324159561931582, 0.10916229659532906, 0.8950419173600699],
      [0.8272584616170457, 0.3468500273719035, -0.4419711486003457],
      [-0.3586918991454304, 0.9315463764698693, 0.05967805269360915]],
     [[0.0006043363069729857, 0.9998037315997964, 0.019802349778505146],
      [0.5549859374670437, 0.01613744654894611, -0.8317031874609515],
      [-0.8318595097679985, 0.01149265408868183, -0.5548672588201102]]),
]

PAIRS = [
    ("biaxial slow -> air", BIAXIAL, AIR, -1), ("biaxial fast -> air", BIAXIAL, AIR, +1),
    ("calcite slow -> air", CALCITE_589, AIR, -1), ("calcite fast -> calcite", CALCITE_589, CALCITE_589, +1),
    ("aragonite slow -> calcite", ARAGONITE, CALCITE_589, -1), ("air -> biaxial", AIR, BIAXIAL, None),
]


def _ours(n_a, Ra, n_b, Rb, s, mode):
    Ra, Rb, s = (np.asarray(x, float) for x in (Ra, Rb, s))
    sol, pw, _ = solve_np(f64(), n_a, Ra, n_b, Rb, s, mode=mode, stokes=(1.0, 1.0, 0.0, 0.0))
    q = np.array([np.asarray(w.q.re) + 1j * np.asarray(w.q.im) for w in sol.waves])
    return pw, q, np.asarray(sol.valid)


def _check(name, n_a, Ra, n_b, Rb, s, mode, tol_power, tol_q, ours=None):
    pw, q, valid = ours if ours is not None else _ours(n_a, Ra[None], n_b, Rb[None], s[None], mode)
    assert valid[0]
    # isotropic incidence: the incident state e1 is the local model's s direction, N x k_t
    e_inc = np.cross([0, 0, 1.0], s) if mode is None else None
    ref = mp_reference.solve(n_a, Ra, n_b, Rb, s, mode, e_inc=e_inc)
    assert abs(pw[0, 0] + pw[1, 0] - ref["R"]) <= tol_power, (name, pw[:, 0], ref["R"])
    assert abs(pw[2, 0] + pw[3, 0] - ref["T"]) <= tol_power, (name, pw[:, 0], ref["T"])
    for ours, theirs in ((q[:2, 0], ref["q_reflected"]), (q[2:, 0], ref["q_transmitted"])):
        for z in theirs:  # each reference wave is one of ours (the slots' order may differ)
            assert np.min(np.abs(ours - z)) <= tol_q * (1 + abs(z)), (name, ours, theirs)


@pytest.mark.parametrize("case", REGRESSIONS, ids=[c[0] for c in REGRESSIONS])
def test_regressions(case):
    name, n_a, n_b, mode, s, Ra, Rb = case
    # near a cut-off (these are) float64 rounding is amplified ~1e3-fold: 1e-11, far from the old errors
    _check(name, n_a, np.array(Ra), n_b, np.array(Rb), np.array(s), mode, 1e-11, 1e-12)


@pytest.mark.parametrize("name,n_a,n_b,mode", PAIRS, ids=[p[0] for p in PAIRS])
def test_random_cases(name, n_a, n_b, mode):
    """30 random orientations and downward wave normals per pair (seeded)."""
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    m = 30
    s = downward_directions(rng, m)
    Ra, Rb = random_rotations(rng, m), random_rotations(rng, m)
    pw, q, valid = _ours(n_a, Ra, n_b, Rb, s, mode)  # one batch (one kernel compile)
    for i in np.nonzero(valid)[0]:
        _check(name, n_a, Ra[i], n_b, Rb[i], s[i], mode, 1e-12, 1e-12,
               ours=(pw[:, i:i + 1], q[:, i:i + 1], valid[i:i + 1]))
