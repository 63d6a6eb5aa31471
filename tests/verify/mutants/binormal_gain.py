"""Mutant: energy gain near a binormal (the paper's Fig. 15 failure, deliberately).

When the incident or an outgoing wave normal lies within 1e-2 rad of a binormal of a
biaxial medium on its side, every outgoing power (and Stokes vector) is multiplied by
1.001."""
import numpy as np

import _wrap
from crystalbox.verify import closed_forms as cf

NEAR = 1e-2
GAIN = 1.001


def on_request(req):
    return [req], None


def _near_binormal(medium, k):
    if medium.get("type") not in ("biaxial", "tensor"):
        return False
    axes = cf.optic_axes_of(medium)
    if len(axes) < 2:
        return False
    k = cf.unit(np.asarray(k, float))
    return bool(np.min(np.arccos(np.clip(np.abs(axes @ k), 0, 1))) < NEAR)


def on_response(req, state, answers):
    resp = answers[0]
    if "waves" not in resp:
        return resp
    media = req["media"]
    near = _near_binormal(media["incident"], req["incident"]["wave_normal"])
    for w in resp["waves"]:
        side = media["incident"] if w["kind"] == "reflected" else media["transmitted"]
        near = near or _near_binormal(side, w["wave_normal"])
    if near:
        for w in resp["waves"]:
            _wrap.scale_wave(w, GAIN)
    return resp


if __name__ == "__main__":
    _wrap.run(on_request, on_response)
