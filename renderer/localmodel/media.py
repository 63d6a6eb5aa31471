"""A medium of the local model as Dr.Jit arrays: principal inverse permittivities, axes, binormals.

Media are lossless, non-magnetic, with a real symmetric relative permittivity ``epsilon``; the model
uses its inverse ``eta = epsilon^-1`` with principal values ``eta_alpha >= eta_beta >= eta_gamma``
(``1/n_alpha^2 ...``) along principal axes ``a_alpha, a_beta, a_gamma`` (Born & Wolf ch. 15).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import drjit as dr

from . import cmath as cm


@dataclass
class MediumArrays:
    """A medium as Dr.Jit arrays (per lane or broadcast).

    ``eta``: principal inverse permittivities, ``eta[0] >= eta[1] >= eta[2]``;
    ``axes``: the matching principal directions (world frame, orthonormal);
    ``isotropic``: a Python bool when known for all lanes (lets the tracer drop
    the anisotropic work), else a per-lane Bool. ``uniaxial`` (static): both sheets
    are quadratics in q (a sphere and an ellipsoid), so the vertex and the roots
    are exact in closed form and the iterations reduce to a polish.
    """

    eta: tuple
    axes: tuple
    isotropic: object
    uniaxial: bool = False  # static: two equal indices in every lane (quadratic sheets, exact roots)
    trace: object = field(init=False)
    split: object = field(init=False)  # eta_alpha - eta_gamma
    b1: tuple = field(init=False)
    b2: tuple = field(init=False)

    def __post_init__(self):
        ea, eb, eg = self.eta
        self.trace = ea + eb + eg
        self.split = ea - eg
        # binormals in the alpha-gamma plane at V from the gamma axis:
        # tan^2 V = (eta_a - eta_b) / (eta_b - eta_g)
        sa = dr.sqrt(dr.maximum(ea - eb, 0))
        sg = dr.sqrt(dr.maximum(eb - eg, 0))
        r = dr.sqrt(sa * sa + sg * sg)
        safe = r > 0
        cosV = dr.select(safe, sg / dr.select(safe, r, 1), 1)
        sinV = dr.select(safe, sa / dr.select(safe, r, 1), 0)
        xa, _, xg = self.axes
        self.b1 = cm.add(cm.scale(xg, cosV), cm.scale(xa, sinV))
        self.b2 = cm.sub(cm.scale(xg, cosV), cm.scale(xa, sinV))

    def apply_eta(self, v):
        return cm.tensor_apply(self.eta, self.axes, v)


def medium(P, n, axes=None, isotropic=None, uniaxial=None) -> MediumArrays:
    """Medium from principal indices ``n = (n_alpha, n_beta, n_gamma)`` (ascending) and their axes.

    ``axes`` are three world-frame vectors (each a 3-tuple of floats or arrays);
    default: the world x, y, z axes. ``isotropic`` and ``uniaxial`` default to
    "all three / two indices equal" evaluated statically when the indices are
    Python numbers (else: not known for all lanes, the general path runs).
    """
    if uniaxial is None:
        uniaxial = (all(isinstance(x, (int, float)) for x in n)
                    and (n[0] == n[1] or n[1] == n[2]) and n[0] != n[2])
    F = P.Float
    n = [x if isinstance(x, F) else F(x) for x in n]
    eta = tuple(1.0 / (x * x) for x in n)
    if axes is None:
        axes = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    axes = tuple(tuple(c if isinstance(c, F) else F(c) for c in a) for a in axes)
    if isotropic is None:
        isotropic = (eta[0] == eta[2])
        if dr.width(isotropic) == 1:
            isotropic = bool(isotropic[0])
    return MediumArrays(eta, axes, isotropic, bool(uniaxial) and isotropic is not True)
