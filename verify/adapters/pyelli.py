r"""pyElli's Berreman 4x4 solver served over the interface protocol.

``python -m crystalbox.verify.adapters.pyelli`` answers requests with an **isotropic incident
medium over an anisotropic half-space** (uniaxial, biaxial or tensor) with pyElli (PyPI
``pyElli``; ``import elli``): its Delta matrix (``Solver4x4.build_delta_matrix``) of the
crystal, whose eigenvectors are the four partial waves (E_x, E_y, H_x, H_y) with normal
wave-vector components q, and its matrix of the isotropic ambient
(``Solver4x4.transition_matrix_iso_halfspace``). The reflection Jones matrix is pyElli's
``r = T_rt T_it^-1``; the transmitted waves are the two forward partial waves themselves,
with the amplitudes ``T_it^-1`` gives them, so the answer has every outgoing wave:

* each propagating transmitted wave: wave normal (k_x, 0, q)/n, phase index n = |(k_x, 0, q)|,
  field E = (E_x, E_y, E_z) with E_z = -(eps_zx E_x + eps_zy E_y + k_x H_y)/eps_zz (the row
  of Maxwell's equations the Delta matrix eliminates), ray along Re(E x H*), H = K x E, and
  power |a|^2 Re(E_x H_y* - E_y H_x*) over the incident flux n cos(theta);
* evanescent transmitted waves (Im q > 0) carry no power and are not listed.

Two choices are the adapter's, not pyElli's:

* **Which partial waves are transmitted.** pyElli 0.23.1's own ordering
  (``transition_matrix_halfspace``: ``np.lexsort((-Re q, -Im q))``) sorts lossless
  crystals' real q by their rounding noise in Im q and in many orientations takes a backward
  wave as transmitted (|r| > 1); the adapter takes the two with positive normal energy flux
  (propagating) or Im q > 0 (evanescent), as tests/local_model/test_pyelli.py does.
* **The basis of two propagating transmitted waves.** They are made orthonormal in the flux
  form and the Delta matrix restricted to their plane is diagonalised there (a Hermitian
  2x2 problem), so their powers add up without cross terms even when their q are close (near an
  optic axis or a binormal LAPACK's eigenvectors mix them). Where the q agree to 1e-12
  (along an optic axis or a binormal) the two waves are the ones that diagonalise the
  transmitted coherency, as the protocol asks.

Frames: pyElli's z is the request's -normal (light goes along +z into the crystal), its
plane of incidence x-z with k_x = n sin(theta) >= 0, its s = +y and p = s x k for incident
and reflected waves alike, Jones matrices in (p, s) order [out, in]. The protocol's s is
normalize(normal x k) = -y, its p = k x s the same vector as pyElli's p.

Unsupported: an anisotropic incident medium (pyElli's ambient is isotropic) and an
isotropic transmitted medium (left to the isotropic adapters).
"""
from __future__ import annotations

import sys

import numpy as np

from .common import Request, Unsupported, change_basis, iso_wave, jones_coherency, s_direction, serve
from ..server import coherency_json

#: the flux form f(u, v) = v^H G u on (E_x, E_y, H_x, H_y): f(u, u) = Re(E_x H_y* - E_y H_x*)
G_FLUX = 0.5 * np.array([[0, 0, 0, 1], [0, 0, -1, 0], [0, -1, 0, 0], [1, 0, 0, 0]], dtype=complex)


def version() -> dict:
    import importlib.metadata

    return {"model": "pyelli", "version": f"pyElli {importlib.metadata.version('pyElli')} (Berreman 4x4)"}


def _epsilon(medium: dict) -> np.ndarray:
    """Relative permittivity of a parsed medium (principal indices and axes as rows)."""
    A = np.asarray(medium["axes"], float)
    return A.T @ np.diag(np.square(medium["n"])) @ A


def _fields(psi, q, kx, eps):
    """(E, H) of a partial wave psi = (E_x, E_y, H_x, H_y) with normal component q (pyElli's frame)."""
    Ex, Ey, Hx, Hy = psi
    Ez = -(eps[2, 0] * Ex + eps[2, 1] * Ey + kx * Hy) / eps[2, 2]
    E = np.array([Ex, Ey, Ez])
    H = np.cross(np.array([kx, 0.0, q]), E)
    return E, H


def _transmitted_basis(delta, q, fwd):
    """The two forward propagating partial waves (eigenvalues ``q[fwd]``) re-based: an orthonormal
    basis of their invariant plane (a sorted Schur form: their eigenvectors from LAPACK may be
    nearly parallel when their q are close), made flux-orthonormal, then eigenvectors of Delta
    restricted to the plane (Hermitian there). Returns (q, V)."""
    from scipy.linalg import schur

    qf = q[fwd]
    gap = np.min(np.abs(np.delete(q, fwd)[:, None] - qf[None, :]))
    _, Zs, sdim = schur(delta, output="complex", sort=lambda x: bool(np.min(np.abs(x - qf)) < gap / 2))
    if sdim != 2:
        raise RuntimeError(f"the transmitted plane is not separated from the backward waves (q = {q})")
    V = Zs[:, :2]
    Gm = V.conj().T @ G_FLUX @ V
    Gm = (Gm + Gm.conj().T) / 2
    L = np.linalg.cholesky(Gm)
    W = V @ np.linalg.inv(L).conj().T  # W^H G W = I
    D2 = np.linalg.pinv(W) @ delta @ W
    q, U = np.linalg.eigh((D2 + D2.conj().T) / 2)
    return q, W @ U


def solve(r: Request) -> dict:
    if r.incident["kind"] != "isotropic":
        raise Unsupported("pyelli answers an isotropic incident medium only (pyElli's ambient is isotropic)")
    if r.transmitted["kind"] == "isotropic":
        raise Unsupported("pyelli answers anisotropic transmitted media only (isotropic pairs are left to "
                          "the isotropic adapters)")
    from elli.solver4x4 import Solver4x4

    n1 = r.incident["n"][0]
    N, k = r.normal, r.k
    s = s_direction(N, k, r.e1)
    Y, Z = -s, -N
    X = np.cross(Y, Z)
    F = np.array([X, Y, Z])  # rows: pyElli's axes in the world frame
    eps = F @ _epsilon(r.transmitted) @ F.T
    kx = float(n1 * np.dot(k, X))
    # the incident flux n1 cos(theta) as pyElli's ambient matrix normalises its amplitudes (its cos is
    # sqrt(1 - sin^2), which loses all digits within ~1e-8 rad of grazing incidence)
    c2 = 1 - (kx / n1) ** 2
    if not c2 > 0:
        raise RuntimeError("pyElli's ambient matrix is singular here: its cos(theta) = sqrt(1 - sin^2) "
                           "rounds to 0 at this grazing incidence")
    q_in = float(n1 * np.sqrt(c2))

    delta = Solver4x4.build_delta_matrix(np.array([kx + 0j]), eps[None].astype(complex))[0]
    q, psi = np.linalg.eig(delta)
    flux = np.real(psi[0] * np.conj(psi[3]) - psi[1] * np.conj(psi[2]))
    scale = np.sum(np.abs(psi) ** 2, axis=0)
    propagating = np.abs(flux) > 1e-8 * scale
    forward = np.where(propagating, flux > 0, np.imag(q) > 0)
    if np.sum(forward) != 2:
        raise RuntimeError(f"expected two transmitted partial waves, found {int(np.sum(forward))} (q = {q})")
    fwd = np.flatnonzero(forward)
    prop = fwd[propagating[fwd]]
    q_f, V = q[fwd].copy(), psi[:, fwd].copy()
    if len(prop) == 2:
        q_f, V = _transmitted_basis(delta, q, fwd)
    elif len(prop) == 1:  # unit flux for the one propagating wave
        j = int(np.flatnonzero(propagating[fwd])[0])
        V[:, j] /= np.sqrt(flux[prop[0]])
    Li = Solver4x4.transition_matrix_iso_halfspace(np.array([kx + 0j]), np.eye(3)[None] * n1 ** 2 + 0j,
                                                   inv=True)[0]
    m = Li @ V  # ambient amplitudes (s+, s-, p+, p-) per unit transmitted amplitude
    T_it, T_rt = m[[2, 0]], m[[3, 1]]
    Tinv = np.linalg.inv(T_it)
    r_ps = T_rt @ Tinv  # pyElli's reflection Jones matrix, (p, s) order

    # the incident wave: protocol Stokes on its e1 -> (s, p) with s = -y -> pyElli's (p, s)
    p_in = np.cross(k, s)
    J_sp = change_basis(jones_coherency(r.stokes / r.stokes[0]), [r.e1, np.cross(k, r.e1)], [s, p_in])
    P = np.array([[0.0, 1.0], [-1.0, 0.0]])  # (s, p) -> (p, s_pyElli = -s)
    J_ps = P @ J_sp @ P.T
    J_r = P.T @ (r_ps @ J_ps @ r_ps.conj().T) @ P  # back on the protocol's (s, p)
    k_r = k - 2 * np.dot(k, N) * N
    waves = [iso_wave("reflected", k_r, n1, float(np.trace(J_r).real), J_r, s)]

    A = Tinv @ J_ps @ Tinv.conj().T  # coherency of the transmitted amplitudes
    idx = [j for j in range(2) if propagating[fwd[j]]] if len(prop) < 2 else [0, 1]
    if len(prop) == 2 and abs(q_f[0] - q_f[1]) <= 1e-12 * max(1.0, abs(q_f[0])):
        # degenerate: any basis of the plane is an eigen-pair; take the one diagonalising the coherency
        w, U = np.linalg.eigh(A)
        V, A = V @ U, np.diag(w).astype(complex)
    entries = []
    for j in idx:
        qj = float(np.real(q_f[j]))
        E, H = _fields(V[:, j], qj, kx, eps)
        K = np.array([kx, 0.0, qj])
        n = float(np.linalg.norm(K))
        S = np.real(np.cross(E, np.conj(H)))
        power = float(np.real(A[j, j])) / q_in  # unit flux per unit amplitude; incident flux q_in
        Ew = F.T @ E
        entries.append({"kind": "transmitted", "wave_normal": [float(x) for x in F.T @ (K / n)],
                        "ray": [float(x) for x in F.T @ (S / np.linalg.norm(S))], "n": n, "power": power,
                        "coherency": coherency_json(np.outer(Ew, Ew.conj())), "_E": Ew})
    _label(entries, r)
    waves.extend(entries)
    return {"total_internal_reflection": not entries, "waves": waves}


def _label(entries, r: Request):
    """o/e in a medium given as uniaxial (o: the wave whose field is across the optic axis), slow/fast
    otherwise (the larger phase index is slow)."""
    med = r.transmitted_json
    if med.get("type") == "uniaxial":
        c = np.asarray(med["optic_axis"], float)
        c = c / np.linalg.norm(c)
        along = [abs(np.vdot(c, e["_E"])) ** 2 / np.vdot(e["_E"], e["_E"]).real for e in entries]
        if len(entries) == 2:
            o = int(np.argmin(along))
            entries[o]["mode"], entries[1 - o]["mode"] = "o", "e"
        elif entries:
            no, n = float(med["n_o"]), entries[0]["n"]
            ne = float(med["n_e"])
            entries[0]["mode"] = "o" if abs(n - no) <= abs(n - ne) and along[0] < 0.5 else "e"
    elif len(entries) == 2:
        slow = int(np.argmax([e["n"] for e in entries]))
        entries[slow]["mode"], entries[1 - slow]["mode"] = "slow", "fast"
    elif entries:
        entries[0]["mode"] = _single_mode(entries[0], r)
    for e in entries:
        e.pop("_E")


def _single_mode(entry, r: Request) -> str:
    """slow or fast for the one propagating transmitted wave (its partner evanescent): slow when its
    index is the larger of the two along its wave normal, whose 1/n^2 are the eigenvalues of the
    inverse permittivity on the plane across the wave normal (Born & Wolf §15.2)."""
    k = np.asarray(entry["wave_normal"], float)
    B = np.linalg.svd(np.eye(3) - np.outer(k, k))[0].T[:2]  # an orthonormal basis across k
    n_sheets = 1 / np.sqrt(np.linalg.eigvalsh(B @ np.linalg.inv(_epsilon(r.transmitted)) @ B.T))
    return "slow" if entry["n"] >= n_sheets.mean() else "fast"


def main(argv=None) -> int:
    return serve(solve, version(), argv)


if __name__ == "__main__":
    sys.exit(main())
