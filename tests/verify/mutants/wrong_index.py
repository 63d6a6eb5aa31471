"""Mutant: a slightly wrong index. Every index of the transmitted medium is raised by 1e-3
before the request reaches the bundled model (epsilon scaled to match for tensors)."""
import _wrap

DN = 1e-3


def on_request(req):
    try:
        med = req["media"]["transmitted"]
    except (KeyError, TypeError):
        return None, None
    t = med.get("type")
    if t == "isotropic":
        med["n"] += DN
    elif t == "uniaxial":
        med["n_o"] += DN
        med["n_e"] += DN
    elif t == "biaxial":
        med["n"] = [x + DN for x in med["n"]]
    elif t == "tensor":
        med["epsilon"] = [[x * (1 + DN / 1.5) ** 2 for x in row] for row in med["epsilon"]]
    return [req], None


def on_response(req, state, answers):
    return answers[0]


if __name__ == "__main__":
    _wrap.run(on_request, on_response)
