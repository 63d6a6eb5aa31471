"""The model's behaviour under the protocol: an invalid request gets an error object.

Its measure reads the raw (requests, responses), since an error object is not a wave
answer (docs/interface-protocol.md, "Errors").
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from .cases import iso, request
from .framework import CaseSet, Check


def build_protocol(rng, cfg):
    N = np.array([0.0, 0.0, 1.0])
    k = cf.unit(np.array([0.3, 0.1, -0.9]))
    good = request("protocol-valid-1", N, iso(1.0), iso(1.5), k, stokes=[1, 0, 0, 0], e1=cf.perpendicular(k))
    bad = request("protocol-missing-normal", N, iso(1.0), iso(1.5), k, stokes=[1, 0, 0, 0], e1=cf.perpendicular(k))
    del bad["normal"]
    good2 = dict(good, id="protocol-valid-2")
    return [good, bad, good2], {}


def m_protocol(requests, responses):
    err = []
    for req, resp in zip(requests, responses):
        if req["id"] == "protocol-missing-normal":
            e = resp.get("error")
            ok = isinstance(e, dict) and e.get("code") == "invalid_request" and "normal" in str(e.get("message"))
        else:
            ok = "waves" in resp and "error" not in resp
        err.append(0.0 if ok else 1.0)
    return np.array(err), [r["id"] for r in requests]


PROTOCOL = CaseSet("protocol", build_protocol, [
    Check("protocol.invalid_request", "protocol", "a request without 'normal' gets an error object (code "
          "invalid_request, message naming the field) and the model keeps answering", 0.0, m_protocol),
], raw=True, judged=("protocol-missing-normal",))
