"""A line of the outgoing waves that crosses the incident wave's own sheet four times.

Then both reflected waves lie on the incident sheet (a slow sheet crossed four times: both reflected
waves are slow, and the fast sheet is evanescent), and near grazing one of them is the incident wave's
mirror partner. crystalbox verify's energy-0070086 is such a case: a tensor medium, its slow wave at
ray-cos 2.4e-5, the partner's q 8.4e-5 from q_in. The answers are checked against the 40-digit
solver (mp_reference.solve_tensor: the tensor as given, all four Booker roots sorted by their flux)
and the wave equation in closed form (verify/closed_forms.py), through the protocol server's scalar
and batched solves.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

import mp_reference
from crystalbox.verify import closed_forms as cf
from crystalbox.verify.server import answer_lines, solve_request

#: crystalbox verify's energy-0070086 (the energy set's chunk 1, case 20086), as the suite sends it
REQUEST = {
    "id": "energy-0070086", "wavelength_nm": 589.3,
    "normal": [-0.8553087572249674, 0.29299243081390947, -0.4273199799916198],
    "media": {
        "incident": {"type": "tensor", "epsilon": [
            [2.5761946236621176, -0.28380502667325874, -0.20494144093168526],
            [-0.28380502667325874, 3.1833610650468755, 0.3174289862113301],
            [-0.20494144093168526, 0.3174289862113301, 2.5651852673580815]]},
        "transmitted": {"type": "biaxial", "n": [1.6878339969333567, 1.725953787175727, 2.0696991990048064],
                        "axes": [[-0.9355082461044932, 0.30945190548486634, 0.17048120031921332],
                                 [-0.29725878782677606, -0.4286156298912651, -0.853185709486903],
                                 [-0.1909490364737412, -0.8488393016376538, 0.4929607544876674]]}},
    "incident": {"wave_normal": [0.07756112899864394, -0.743286382739157, -0.6644619059833266],
                 "power": 1.0, "mode": "slow"},
}


@pytest.fixture(scope="module")
def reference():
    media = REQUEST["media"]
    eps_t = cf.epsilon_of(media["transmitted"])
    return mp_reference.solve_tensor(media["incident"]["epsilon"], eps_t, REQUEST["normal"],
                                     REQUEST["incident"]["wave_normal"], -1)


@pytest.fixture(scope="module", params=["scalar", "batched"])
def answer(request):
    if request.param == "scalar":
        return solve_request(REQUEST)
    # the batch path, with a second lane of another geometry so that the solve runs over lanes
    other = json.loads(json.dumps(REQUEST))
    other["id"] = "other"
    other["incident"]["wave_normal"] = list(cf.unit(np.array([0.3, -0.5, -0.8])))
    out = answer_lines([json.dumps(REQUEST), json.dumps(other)])
    return out[0]


def _q(w, normal):
    """A reported wave's normal component q = n k̂·N (into the incident medium)."""
    return w["n"] * float(np.dot(w["wave_normal"], cf.unit(np.asarray(normal))))


def test_the_reference_has_four_slow_crossings(reference):
    # the premise: both reflected waves of the 40-digit solve are on the slow sheet
    assert reference["sheets_reflected"] == [-1, -1]
    assert all(abs(z.imag) == 0 for z in reference["q_reflected"])


def test_energy(answer):
    total = sum(w["power"] for w in answer["waves"])
    assert abs(total - 1) <= 1e-12, (total - 1, [(w["kind"], w["mode"], w["power"]) for w in answer["waves"]])


def test_reflected_waves_are_the_two_slow_eigenwaves(answer, reference):
    eps = np.asarray(REQUEST["media"]["incident"]["epsilon"])
    refl = [w for w in answer["waves"] if w["kind"] == "reflected"]
    assert len(refl) == 2
    # labelled as the reference's sheets (both slow), yet two distinct waves: each one of the
    # reference's two reflected roots (in its own frame q is the same number: k·N)
    assert [w["mode"] for w in refl] == ["slow", "slow"]
    ours = sorted(_q(w, REQUEST["normal"]) for w in refl)
    theirs = sorted(z.real for z in reference["q_reflected"])
    # (the model's q is k·N of its reported unit wave normal: rounding of n k̂ is ~1e-16 of n)
    assert np.allclose(ours, theirs, rtol=0, atol=1e-14), (ours, theirs)
    for w in refl:
        k = np.asarray(w["wave_normal"])
        n_slow, _ = cf.phase_indices(eps, k)
        assert abs(w["n"] - n_slow) <= 1e-12 * n_slow, (w["n"], n_slow)
        C = np.array([[complex(*z) for z in row] for row in w["coherency"]])
        assert cf.eigenwave_residual(eps, w["n"], k, C) <= 1e-12


def test_powers_match_the_reference(answer, reference):
    refl = sorted((w for w in answer["waves"] if w["kind"] == "reflected"), key=lambda w: _q(w, REQUEST["normal"]))
    trans = [w for w in answer["waves"] if w["kind"] == "transmitted"]
    # each reflected wave's own power (the pair's cross term vanishes for eigenwaves of distinct q)
    order = np.argsort([z.real for z in reference["q_reflected"]])
    for w, i in zip(refl, order):
        assert abs(w["power"] - reference["powers_reflected"][i]) <= 1e-12, (w["power"], reference)
    assert abs(sum(w["power"] for w in trans) - reference["T"]) <= 1e-12
