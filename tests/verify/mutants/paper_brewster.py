"""Mutant: the paper's Brewster formula theta_B = arctan(n1/n2) (formula (3) as printed).

For isotropic-isotropic requests it answers with the Fresnel reflection of the *swapped*
indices (n1 <-> n2, same geometry), whose p-zero lies at arctan(n1/n2): it asks the bundled
model both the request and its swapped copy, takes the reflected power and polarization
from the copy, and gives the refracted wave the rest of the power (energy is conserved, so
only the Fresnel/Brewster physics can catch it)."""
import copy

import _wrap


def on_request(req):
    try:
        m = req["media"]
        if m["incident"]["type"] != "isotropic" or m["transmitted"]["type"] != "isotropic":
            return [req], None
    except (KeyError, TypeError):
        return None, None
    swapped = copy.deepcopy(req)
    swapped["id"] = req["id"] + "-swapped"
    swapped["media"]["incident"], swapped["media"]["transmitted"] = m["transmitted"], m["incident"]
    return [req, swapped], "swap"


def on_response(req, state, answers):
    resp = answers[0]
    if state != "swap" or "waves" not in resp or "waves" not in answers[1]:
        return resp
    r_swapped = [w for w in answers[1]["waves"] if w["kind"] == "reflected"][0]
    R = r_swapped["power"]
    for w in resp["waves"]:
        if w["kind"] == "reflected":
            w["power"], w["coherency"] = R, r_swapped["coherency"]
            if "stokes" in r_swapped:
                w["stokes"] = r_swapped["stokes"]
        else:
            _wrap.scale_wave(w, (1 - R) / w["power"] if w["power"] > 0 else 0.0)
    return resp


if __name__ == "__main__":
    _wrap.run(on_request, on_response)
