"""The random energy set keeps its mix: media pairs, near-axis and grazing incidence, modes, and
physical incident waves (each checked case by case with the one-request closed forms)."""
import collections

import numpy as np


def _cases(m=4000):
    from crystalbox.verify.numerical.energy import random_cases

    return random_cases(np.random.default_rng(7), m)


def test_energy_set_mix():
    from crystalbox.verify import closed_forms as cf
    from crystalbox.verify.numerical.cases import physical_incidence

    reqs = _cases()
    m = len(reqs)
    kinds = ("isotropic", "uniaxial", "biaxial", "tensor")
    pairs = collections.Counter((r["media"]["incident"]["type"], r["media"]["transmitted"]["type"]) for r in reqs)
    assert set(pairs) == {(a, b) for a in kinds for b in kinds}, pairs
    iso_iso = pairs[("isotropic", "isotropic")] / m
    assert 0.07 < iso_iso < 0.13, iso_iso
    near_in = near_out = grazing = vacuum = twins = 0
    modes = collections.defaultdict(set)
    for r in reqs:
        mi, mt, inc = r["media"]["incident"], r["media"]["transmitted"], r["incident"]
        N, k = np.array(r["normal"]), np.array(inc["wave_normal"])
        assert abs(np.linalg.norm(N) - 1) < 1e-12 and abs(np.linalg.norm(k) - 1) < 1e-12
        if mi["type"] == "isotropic":
            assert abs(np.dot(inc["e1"], k)) < 1e-12 and inc["stokes"][0] == 1
            assert np.dot(k, N) < 0
        else:
            modes[mi["type"]].add(inc["mode"])
            assert physical_incidence(mi, N, k, inc["mode"]), r["id"]
        ax_in, ax_out = cf.optic_axes_of(mi), cf.optic_axes_of(mt)
        if len(ax_in) and np.min(np.arccos(np.minimum(1, np.abs(ax_in @ k)))) < 1.01e-3:
            near_in += 1
        elif len(ax_out) and np.min(np.arccos(np.minimum(1, np.abs(ax_out @ N)))) < 1.01e-3:
            near_out += 1
        elif abs(np.dot(k, N)) < 1.01e-3:
            grazing += 1
        vacuum += mi["type"] != "isotropic" and mt == {"type": "isotropic", "n": 1.0}
        if mi["type"] == mt["type"] != "isotropic" and mi != mt:
            same = {"uniaxial": lambda a: (a["n_o"], a["n_e"]), "biaxial": lambda a: tuple(a["n"]),
                    "tensor": lambda a: tuple(np.round(np.linalg.eigvalsh(a["epsilon"]), 9))}[mi["type"]]
            twins += same(mi) == same(mt)
    assert modes == {"uniaxial": {"slow", "fast", "o", "e"}, "biaxial": {"slow", "fast"},
                     "tensor": {"slow", "fast"}}, modes
    # the declared mix (docs/verify.md): an anisotropic incident medium in 60 % of the cases, 20 % of
    # them near its axis (12 %); near an axis of the crystal behind the interface (10 % of those with
    # one, and the cases from an isotropic medium the first branch leaves: 12 %); grazing, 10 % of the
    # rest (12 % after the near-axis ones); crystal-vacuum half of the crystal-isotropic 30 %; twins 10 %
    for what, got, lo, hi in (("near the incident axis", near_in, 0.09, 0.15),
                              ("near the transmitted axis", near_out, 0.08, 0.15),
                              ("grazing", grazing, 0.09, 0.15), ("crystal-vacuum", vacuum, 0.12, 0.18),
                              ("twins", twins, 0.08, 0.13)):
        assert lo < got / m < hi, (what, got / m)
