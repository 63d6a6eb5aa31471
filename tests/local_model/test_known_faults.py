"""Local-model faults found by ``crystalbox verify --full`` (10^6 random energy cases) and not yet
mended, kept here as their exact requests so that they stay visible and so that a fix shows: each
test is a strict xfail, so it fails the suite as soon as the model answers the case right (then the
mark goes and the request joins verify's hard-regressions set).

The expected values are the suite's own laws, independent of the model: outgoing powers sum to the
incident power (lossless media), and every wave solves its medium's wave equation
(verify/closed_forms.py).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from crystalbox.verify import closed_forms as cf
from crystalbox.verify.batch import Batch
from crystalbox.verify.server import answer_lines

#: isotropic (n = 2.09) onto a general tensor, beyond the critical angle: the model reports total
#: internal reflection with a reflected power of 23.99
TIR_ONTO_TENSOR = {
    "id": "energy-0264833", "wavelength_nm": 589.3,
    "normal": [-0.8733987751748709, 0.3699695237837187, 0.31669722290270214],
    "media": {"incident": {"type": "isotropic", "n": 2.0909236218117595},
              "transmitted": {"type": "tensor", "epsilon": [
                  [3.503562510480953, -0.1742971428468889, -0.47148604669659344],
                  [-0.1742971428468889, 2.8111452523433913, -0.9955474418917237],
                  [-0.47148604669659344, -0.9955474418917237, 2.852411857799831]]}},
    "incident": {"wave_normal": [-0.08214301243992035, -0.8217804652418917, -0.5638522789296105],
                 "stokes": [1.0, 0.11592772830490916, -0.033486764221871336, -0.1539391333156533],
                 "e1": [0.9954300494848678, -0.04000622649941994, -0.08670939063233551]},
}

#: a biaxial crystal's slow wave into air, totally reflected into two slow waves: energy holds, but
#: one reflected wave misses its wave equation by 6e-4
BIAXIAL_TIR_TWO_SLOW = {
    "id": "energy-0278015", "wavelength_nm": 589.3,
    "normal": [-0.6644303137764197, 0.5006126442631422, 0.5549048013297716],
    "media": {"incident": {"type": "biaxial", "n": [1.8171373874284245, 1.8246630840082316, 2.1886412958776194],
                           "axes": [[0.74727581120025, -0.6383368460560495, -0.18467520938724805],
                                    [0.18647358558437718, 0.4681810429018308, -0.8637326628920897],
                                    [0.6378138159951653, 0.6110094778598526, 0.4688933291177385]]},
              "transmitted": {"type": "isotropic", "n": 1.0}},
    "incident": {"wave_normal": [0.7509477654311923, 0.4989523998118381, 0.43257826611597877],
                 "power": 1.0, "mode": "slow"},
}


def _answer(req):
    (resp,) = answer_lines([json.dumps(req)])
    assert "error" not in resp, resp
    return resp


def _worst_eigenwave_residual(req) -> float:
    """The largest wave-equation residual over the answer's waves (the suite's all.eigenwave law)."""
    b = Batch([req], [_answer(req)])
    return float(np.nanmax(cf.eigenwave_residual(b.wave_eps(), b.n, b.k, b.C)))


@pytest.mark.xfail(strict=True, reason="known fault: reflected power 23.99 under TIR onto a tensor medium")
def test_tir_onto_a_tensor_medium_conserves_energy():
    resp = _answer(TIR_ONTO_TENSOR)
    total = sum(w["power"] for w in resp["waves"])
    assert abs(total - 1.0) <= 1e-12, total


@pytest.mark.xfail(strict=True, reason="known fault: a reflected slow wave misses its wave equation by 6e-4")
def test_biaxial_tir_into_two_slow_waves_solves_the_wave_equation():
    err = _worst_eigenwave_residual(BIAXIAL_TIR_TWO_SLOW)
    assert err <= 1e-12, err


#: a biaxial crystal's wave (verify --cases 2000's energy-0000684): one outgoing wave misses its wave
#: equation by 1.25e-12 (tolerance 1e-12)
BIAXIAL_EIGENWAVE_1E12 = {'id': 'energy-0000684', 'wavelength_nm': 589.3, 'normal': [-0.7199170438584572, -0.5620313848174148, 0.4072347878586985], 'media': {'incident': {'type': 'biaxial', 'n': [1.4366771059209311, 1.6217796191881666, 2.19976821885593], 'axes': [[-0.43995877864137145, -0.8788893140623074, -0.1843633551535641], [-0.8495745577441772, 0.340840850365268, 0.402555071457393], [-0.2909627878787566, 0.3337380534931066, -0.8966379245383579]]}, 'transmitted': {'type': 'uniaxial', 'n_o': 1.4180752116497717, 'n_e': 1.5851662947057228, 'optic_axis': [-0.3519648655296498, 0.7814735577269519, -0.5151891031517224]}}, 'incident': {'wave_normal': [0.49950542806313664, 0.2746854308235297, 0.8216095431704494], 'power': 1.0, 'mode': 'fast'}}


@pytest.mark.xfail(strict=True, reason="known fault: an outgoing wave misses its wave equation by 1.25e-12")
def test_biaxial_case_of_the_2000_case_set_solves_the_wave_equation():
    err = _worst_eigenwave_residual(BIAXIAL_EIGENWAVE_1E12)
    assert err <= 1e-12, err
