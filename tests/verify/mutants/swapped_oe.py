"""Mutant: swapped o/e polarizations. In every answer with both an o and an e wave on the same
side, the two waves exchange their coherency matrices (directions and powers untouched)."""
import _wrap


def on_request(req):
    return [req], None


def on_response(req, state, answers):
    resp = answers[0]
    for kind in ("reflected", "transmitted"):
        o = [w for w in resp.get("waves", []) if w["kind"] == kind and w["mode"] == "o"]
        e = [w for w in resp.get("waves", []) if w["kind"] == kind and w["mode"] == "e"]
        if o and e:
            o[0]["coherency"], e[0]["coherency"] = e[0]["coherency"], o[0]["coherency"]
    return resp


if __name__ == "__main__":
    _wrap.run(on_request, on_response)
