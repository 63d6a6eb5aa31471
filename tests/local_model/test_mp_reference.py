"""The local model against an independent 40-digit solver (tests/local_model/mp_reference.py).

The reference finds all four roots of each medium's Booker quartic and sorts them by the direction
of energy flow; the local model solves each index-surface sheet on its own (see the docstrings of
crystalbox.renderer.localmodel.surface and .roots). They share no code. Compared: the reflected
and transmitted power fractions (cross terms of each side's pair included) and the normal
components q of the outgoing waves, in float64.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from lm_cases import ARAGONITE, BIAXIAL, CALCITE_589, downward_directions, f64, random_rotations, solve_np
import mp_reference

AIR = (1.0, 1.0, 1.0)
I3 = np.eye(3).tolist()

#: hard cases for the root finder, each guarding one of its safeguards (inputs: wave normal,
#: incident axes, transmitted axes); what a root finder without that safeguard reports is in brackets
REGRESSIONS = [
    # (1.3,1.4,1.5) slow wave, total internal reflection near a conical point: G = F/(q - q_in)
    # is not monotone there, and Newton with a substitute slope crawls (reflected R 7.4)
    ("biaxial slow -> air, conical point, G not monotone", BIAXIAL, AIR, -1,
     [-0.7818710691765249, 0.6178313521729393, -0.08343890853142148],
     [[-0.8878617978228136, 0.06318111370418428, 0.45575165917190086],
      [-0.4337620058667715, -0.4453202995180148, -0.7832881673455949],
      [0.15346644660405884, -0.8931393943323096, 0.4227884483502816]], I3),
    ("biaxial slow -> air, conical point, G not monotone (2)", BIAXIAL, AIR, -1,  # (R 1 + 2.4e-5)
     [0.3815971785310728, 0.904665634208485, -0.18964093339594187],
     [[0.8156390361572465, 0.4486565787929585, -0.3652947262174416],
      [0.4869599113723643, -0.1914227883299382, 0.8521897446133757],
      [0.3124148002459181, -0.8729631094231813, -0.3746096664176106]], I3),
    # (1.3,1.4,1.5) slow wave, TIR: on the reflected side the slow sheet has a local maximum 1e-5
    # below zero (a near-tangent evanescent pair) before its partner root; 1e-7 from the root Newton
    # on G measures a true slope under a tenth of the sheet's curvature estimate there, which must not
    # count as wrong-signed (else it bisects away: R + T 1.69, one reflected wave carrying flux
    # towards the interface). Cases a 2^20-case sweep finds.
    ("biaxial slow -> air, local maximum before the partner", BIAXIAL, AIR, -1,
     [-0.22543928984203668, 0.9623628029525898, -0.15177273170353436],
     [[0.7247357590942219, -0.5658420029847551, -0.3931677849828522],
      [0.5009760742081713, 0.040975071894556736, 0.8644906110272133],
      [-0.4730550206488572, -0.823494912638467, 0.3131694051108328]], I3),
    ("biaxial slow -> air, local maximum before the partner (2)", BIAXIAL, AIR, -1,  # (R + T 1 + 2e-4)
     [0.8163573095806951, -0.5488004470785837, -0.17994113587647448],
     [[-0.7716397267577848, 0.15563962648397897, 0.6167239566914025],
      [-0.533116485353594, -0.6871081291918397, -0.4936286375836816],
      [0.34692786733469894, -0.7096891752495722, 0.6131739797155287]], I3),
    # crystalbox verify's energy-0004869 (strong biaxial slow wave into a uniaxial crystal): the line
    # crosses the slow sheet four times, the reflected partner lies 1.7e-8 from q_in across a conical
    # point, so an exclusion window around q_in must be at rounding level (1e-6 discards it: R + T 2.58)
    ("verify energy-0004869, partner 1.7e-8 from q_in", (1.3221929704906341, 1.409843493958835, 1.7789477652390566),
     (1.964225034771621, 2.0369860451824677, 2.0369860451824677), -1,
     [-0.7586351170722868, -0.6431538688687194, -0.10404739354695867],
     [[0.9134661776814682, -0.31289874343345647, 0.26014211229589945],
      [-0.2337940215798054, 0.11967552399775302, 0.9648928046313767],
      [-0.33304638972003564, -0.9422166127348993, 0.036165687893678924]],
     [[-0.6154652709800749, -0.7843102895583765, 0.0778451662614881],
      [-0.32405642464529166, 0.3418467507032709, 0.8821157705651375],
      [-0.7184635925803989, 0.5176853955120537, -0.46455559130204765]]),
    # verify's energy-0000846 (tensor medium, fast wave, TIR): the partner on the incident's own sheet
    # lies 5e-7 from q_in and G is flat until there: it needs the geometric bisection in q − q_in
    # (16 plain bisections stop short: one wave's power -0.21)
    ("verify energy-0000846, partner 5e-7 from q_in", (1.404661356914653, 1.7832729015542303, 2.166125422462089),
     AIR, +1, [0.7306535559819675, 0.6624103741540687, -0.1654021684984139],
     [[0.9712969714686914, 0.09605321071320104, -0.21761427785748605],
      [0.21835913291207756, 0.002815792439117116, 0.9758644170102895],
      [0.09434766711283742, -0.9953722178284017, -0.018239125136356706]], I3),
    # calcite's evanescent pair from the exact quadratic sheets (from the Booker quartic q is 3e-10 off:
    # R 1 + 3e-10)
    ("aragonite slow -> calcite, uniaxial evanescent pair", ARAGONITE, CALCITE_589, -1,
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
    # near a cut-off float64 rounding is amplified ~1e3-fold: 1e-11, far below a wrong root's; the two
    # conical-point cases are conditioned by their root separation (1.7e-8, 5e-7: a rounding eps in the
    # sheet moves q by ~eps/separation), so they get 1e-6 in power and 1e-10 in q
    conical = name.startswith("verify")
    _check(name, n_a, np.array(Ra), n_b, np.array(Rb), np.array(s), mode, 1e-6 if conical else 1e-11,
           1e-10 if conical else 1e-12)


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
