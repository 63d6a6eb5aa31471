r"""Reflection off anisotropic half-spaces: the local model against pyElli's Berreman 4x4 solver.

Independent implementation: pyElli (PyPI ``pyElli``, tested with 0.23.1) solves the
same boundary problem by Berreman's 4x4 method: the eigen-decomposition of the
Delta matrix of the substrate (``Solver4x4.build_delta_matrix``) gives the four
partial waves, the isotropic ambient is expanded in s/p waves
(``Solver4x4.transition_matrix_iso_halfspace``) and the reflection Jones matrix is
``r = T_rt T_it^-1``. The local model (:mod:`crystalbox.renderer.localmodel`)
instead solves each index-surface sheet for its normal wave-vector component and
a 4x4 tangential-field system; the two share no code.

Conventions (checked, not assumed: with them the full complex Jones matrices agree
to ~1e-15):

* Geometry. pyElli stacks along z, light goes from the front (ambient, z < 0) to
  the back half-space (the crystal), plane of incidence x-z, ``theta_i`` in degrees
  from the normal, ``k_x = n_ambient sin(theta_i)``. In the local model that is
  ``normal = (0, 0, -1)`` (into the incident medium) and
  ``wave_normal = (sin, 0, cos)``.
* Crystal orientation. ``elli.rotation_euler(p, n, r)`` is z-x'-z' (intrinsic)
  and pyElli's tensor is ``R diag(n_x^2, n_y^2, n_z^2) R^T``, so the crystal's
  principal axis i lies along the column ``R[:, i]`` of the lab frame; the local
  medium gets the same columns, sorted by ascending index.
* Materials are dispersion laws in pyElli: constant-index
  (``ConstantRefractiveIndex``) dispersions here, wavelength 589.3 nm (irrelevant
  for a half-space).
* Polarization bases. pyElli indexes Jones matrices (p, s) (index 0 = p), entry
  [out, in]; s = +y, p = s x k_hat for both the incident and the reflected wave.
  The local model's s direction is ``normalize(N x k_t) = -y`` and its p is
  ``k_hat x s = +y x k_hat``: s flips sign, p does not, so
  ``r_sp`` and ``r_ps`` change sign between the two and ``r_ss``, ``r_pp`` do not.
  (At normal incidence the local model is given ``e1 = (0, -1, 0)``, the same s.)

**pyElli's own mode sort is not used for the substrate.** pyElli 0.23.1's
``transition_matrix_halfspace`` orders the Delta eigenvalues with
``np.lexsort((-Re q, -Im q))``, whose primary key is the *last* one, ``-Im q``;
for a lossless crystal the propagating q are real up to LAPACK rounding
(|Im q| ~ 1e-17 .. 1e-15) and that noise decides which two of the four waves are
taken as transmitted, so in a large fraction of random orientations pyElli takes a
backward wave and returns |r| >> 1 (e.g. calcite, ambient n = 1, Euler (73.64,
140.49, 141.60) deg, theta 58.07 deg: q = 1.2351, 1.4247, -1.4247, -1.4134 sorted
with -1.4247 first). The reference below therefore keeps pyElli's Delta matrix,
its ambient matrix and its Jones extraction, and picks the two transmitted waves
physically: positive normal energy flux ``Re(E_x H_y* - E_y H_x*)`` for a
propagating wave, ``Im q > 0`` (decay into the crystal) for an evanescent one.
:func:`test_batched_reference_is_pyelli` checks that this is exactly pyElli's
public API with only that choice replaced, and that unmodified pyElli agrees
wherever its own sort happens to pick the transmitted waves;
:func:`test_reference_against_40_digit_berreman` checks the reference against the
same formulation in 40-digit arithmetic (mpmath).

Tolerance. Both are float64; the observed difference is 2e-15 .. 8e-15 on
well-conditioned lanes. Near a critical angle a transmitted wave and its backward
partner coalesce (q -> 0, a near-double root): an error eps in the dispersion
relation becomes ~eps/gap in q and ~eps/gap^2 in r (gap = the smallest distance
between a transmitted and a backward eigenvalue q). The local model shows that
loss more than the eigen-decomposition does (40-digit check, calcite under
n = 1.5: at gap 0.08 the local model is off by 3e-13, the reference by 2e-15; at
gap 0.003, 1.9e-12 and 3.4e-13). The per-lane tolerance is ``64 eps (1 + gap^-2)``
(1.8e-14 on a well-conditioned lane), about twice the worst ratio to
``eps (1 + gap^-2)`` seen over 240 000 random lanes (outside the both-evanescent
set; that set is tested on its own below).
"""
from __future__ import annotations

import numpy as np
import pytest

import crystalbox  # noqa: F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)

elli = pytest.importorskip("elli")
from elli.dispersions import ConstantRefractiveIndex  # noqa: E402
from elli.solver4x4 import Solver4x4  # noqa: E402

EPS = 2.0 ** -52
WAVELENGTH_NM = 589.3

# calcite at 589.3 nm (n_o, n_e; Ghosh 1999); aragonite n = 1.530, 1.680, 1.685 (Deer, Howie & Zussman);
# the hypothetical biaxial crystal of the paper's tests, (1.3, 1.4, 1.5) (data/materials/ gives the sources).
CALCITE = ("uniaxial", (1.65834, 1.48613))          # (n_o, n_e), e along crystal z
BIAXIAL = ("biaxial", (1.3, 1.4, 1.5))              # n along crystal x, y, z
ARAGONITE = ("biaxial", (1.530, 1.680, 1.685))
SUBSTRATES = {"calcite": CALCITE, "biaxial_1.3_1.4_1.5": BIAXIAL, "aragonite": ARAGONITE}
AMBIENTS = (1.0, 1.5)


# ----------------------------------------------------------------------------- geometry


def crystal_indices(sub):
    """Principal indices along the crystal x, y, z axes (pyElli's dispersion_x, _y, _z)."""
    kind, n = sub
    return (n[0], n[0], n[1]) if kind == "uniaxial" else tuple(n)


def euler_matrices(angles_deg: np.ndarray) -> np.ndarray:
    return np.array([elli.rotation_euler(p, n, r) for p, n, r in angles_deg])


def binormal_to_normal(sub) -> np.ndarray:
    """Rotation putting the crystal's first binormal (alpha-gamma plane, V from gamma) along z."""
    na, nb, ng = crystal_indices(sub)
    ea, eb, eg = 1 / na**2, 1 / nb**2, 1 / ng**2
    V = np.arctan(np.sqrt((ea - eb) / (eb - eg)))  # Born & Wolf 15.3 (36)
    c, s = np.cos(V), np.sin(V)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def orientations(rng, n_random):
    """Random Euler angles and incidence angles, plus a grid of special ones."""
    ang = rng.uniform(0, [360, 180, 360], size=(n_random, 3))
    theta = rng.uniform(0, 85, n_random)
    R = euler_matrices(ang)
    grid = np.array([(p, n, r) for p in (0, 30, 45, 90) for n in (0, 45, 90, 135, 180)
                     for r in (0, 45, 90)], dtype=float)
    thetas = np.array([0.0, 20.0, 45.0, 70.0, 85.0])
    Rg = euler_matrices(grid)
    R = np.concatenate([R, np.repeat(Rg, len(thetas), axis=0)])
    theta = np.concatenate([theta, np.tile(thetas, len(grid))])
    return R, theta


# ----------------------------------------------------------------------------- reference (pyElli)


def substrate_tensor(sub, R):
    return (R @ np.diag(np.square(crystal_indices(sub))) @ np.swapaxes(R, 1, 2)).astype(complex)


def transmitted_modes(delta):
    """Eigen-decomposition of Delta and the physical choice of the two transmitted waves.

    psi = (E_x, E_y, H_x, H_y) (pyElli's ordering); normal flux Re(E_x H_y* - E_y H_x*).
    """
    q, psi = np.linalg.eig(delta)
    Sz = np.real(psi[:, 0] * np.conj(psi[:, 3]) - psi[:, 1] * np.conj(psi[:, 2]))
    propagating = np.abs(Sz) > 1e-8 * np.sum(np.abs(psi) ** 2, axis=1)
    forward = np.where(propagating, Sz > 0, np.imag(q) > 0)
    return q, psi, forward, propagating


def fixed_halfspace(delta):
    """pyElli's exit matrix L with the transmitted waves chosen physically (columns 0, 2)."""
    q, psi, forward, _ = transmitted_modes(delta)
    if not np.all(np.sum(forward, axis=1) == 2):
        raise AssertionError("reference: could not identify two transmitted waves")
    order = np.argsort(~forward, axis=1, kind="stable")
    L = np.take_along_axis(psi, order[:, None, :], axis=2)
    return L[:, :, [0, 2, 1, 3]]


class FixedModeSolver(Solver4x4):
    """pyElli's Solver4x4 with only the substrate's transmitted-wave selection replaced."""

    transition_matrix_halfspace = staticmethod(fixed_halfspace)


def reference(n_ambient, eps_sub, theta):
    """Batched pyElli reflection Jones matrices, (p, s) order, plus conditioning data.

    The same steps as ``Solver4x4.calculate`` with no layers (lanes in place of
    wavelengths): ``m = L_front^-1 L_back``, ``r = m[[3,1],[2,0]] m[[2,0],[2,0]]^-1``.
    """
    N = len(theta)
    kx = n_ambient * np.sin(np.deg2rad(theta)) + 0j
    eps_f = np.zeros((N, 3, 3), complex)
    eps_f[:, [0, 1, 2], [0, 1, 2]] = n_ambient ** 2
    delta = Solver4x4.build_delta_matrix(kx, eps_sub)
    m = Solver4x4.transition_matrix_iso_halfspace(kx, eps_f, inv=True) @ fixed_halfspace(delta)
    r = m[:, 3::-2, 2::-2] @ np.linalg.inv(m[:, 2::-2, 2::-2])
    q, _, forward, propagating = transmitted_modes(delta)
    D = np.abs(q[:, :, None] - q[:, None, :])
    gap = np.where(forward[:, :, None] & ~forward[:, None, :], D, np.inf).min(axis=(1, 2))
    n_evanescent = np.sum(forward & ~propagating, axis=1)
    return r, gap, n_evanescent


def pyelli_material(sub, R):
    kind, n = sub
    if kind == "uniaxial":
        mat = elli.UniaxialMaterial(ConstantRefractiveIndex(n=n[0]), ConstantRefractiveIndex(n=n[1]))
    else:
        mat = elli.BiaxialMaterial(*(ConstantRefractiveIndex(n=x) for x in n))
    mat.set_rotation(R)
    return mat


def pyelli_public(n_ambient, sub, R, theta, solver=Solver4x4):
    front = elli.IsotropicMaterial(ConstantRefractiveIndex(n=n_ambient))
    structure = elli.Structure(front, [], pyelli_material(sub, R))
    return structure.evaluate(WAVELENGTH_NM, float(theta), solver=solver).jones_matrix_r[0]


# ----------------------------------------------------------------------------- the local model


STOKES_IN = (1.0, 0.3, -0.5, 0.6)  # an elliptical, partially polarized input (on e1 = s, e2 = p)


def local(n_ambient, sub, R, theta):
    """Local model, float64, all lanes in one solve; Jones matrix mapped to pyElli's (p, s) order."""
    import drjit as dr

    from crystalbox.jit import precision
    from crystalbox.renderer import localmodel as lm

    P = precision("float64")
    F = P.Float
    ambient = lm.medium(P, (n_ambient,) * 3, isotropic=True)
    n = np.array(crystal_indices(sub))
    order = np.argsort(n, kind="stable")
    axes = tuple(tuple(F(R[:, c, i]) for c in range(3)) for i in order)
    crystal = lm.medium(P, tuple(float(n[i]) for i in order), axes, isotropic=False)
    th = np.deg2rad(theta)
    zero = F(np.zeros_like(th))
    sol = lm.solve(P, ambient, crystal, (zero, zero, zero - 1.0), (F(np.sin(th)), zero, F(np.cos(th))),
                   e1=(zero, zero - 1.0, zero))
    T = lm.iso_jones(sol, "reflected")

    def const(v):
        return F(np.full(len(theta), v))

    s_pol = tuple(const(v) for v in (1, 1, 0, 0))
    p_pol = tuple(const(v) for v in (1, -1, 0, 0))
    stokes = tuple(const(v) for v in STOKES_IN)
    outs = [T[i][j].re for i in range(2) for j in range(2)] + [T[i][j].im for i in range(2) for j in range(2)]
    for S in (s_pol, p_pol):
        for side in ("reflected", "transmitted"):
            outs.append(lm.power(sol, sol.wave(side, "fast"), S) + lm.power(sol, sol.wave(side, "slow"), S))
    outs += list(lm.iso_stokes(sol, "reflected", stokes))
    dr.eval(*outs)
    o = np.array([np.asarray(x) for x in outs])
    M = (o[0:4] + 1j * o[4:8]).reshape(2, 2, -1)           # [out s,p][in s,p]
    M = M * np.array([[1, -1], [-1, 1]])[:, :, None]        # s_local = -s_pyElli
    r = np.moveaxis(M[::-1, ::-1], 2, 0)                    # -> (p, s) order
    return dict(r=r, Rs=o[8], Ts=o[9], Rp=o[10], Tp=o[11], stokes_r=o[12:16])


def reference_stokes(r_ps_order):
    """Outgoing Stokes on the local (s, p) basis from the reference Jones matrix."""
    T = r_ps_order[:, ::-1, ::-1] * np.array([[1, -1], [-1, 1]])  # back to local (s, p), local signs
    S0, S1, S2, S3 = STOKES_IN
    J = 0.5 * np.array([[S0 + S1, S2 - 1j * S3], [S2 + 1j * S3, S0 - S1]])
    Jo = T @ J @ np.conj(np.swapaxes(T, 1, 2))
    return np.array([(Jo[:, 0, 0] + Jo[:, 1, 1]).real, (Jo[:, 0, 0] - Jo[:, 1, 1]).real,
                     2 * Jo[:, 0, 1].real, -2 * Jo[:, 0, 1].imag])


# ----------------------------------------------------------------------------- tests


def _compare(n_ambient, sub, R, theta, lanes):
    r_ref, gap, _ = reference(n_ambient, substrate_tensor(sub, R), theta)
    out = local(n_ambient, sub, R, theta)
    r_ref, gap = r_ref[lanes], gap[lanes]
    tol = 64 * EPS * (1 + gap ** -2)
    r = out["r"][lanes]
    failures = []

    def check(name, a, b, t):
        err = np.abs(a - b)
        while err.ndim > 1:
            err = err.max(axis=-1)
        bad = np.flatnonzero(~(err <= t))
        if bad.size:
            i = bad[np.argmax(err[bad] / t[bad])]
            k = np.flatnonzero(lanes)[i]
            failures.append(f"{name}: {bad.size}/{len(err)} lanes over tolerance; worst lane {k} "
                            f"(theta {theta[k]:.6g} deg, R={R[k].round(6).tolist()}): |diff| {err[i]:.3g} "
                            f"> tol {t[i]:.3g}")
        return err.max()

    worst = {}
    worst["r (complex)"] = check("complex Jones matrix", r, r_ref, tol)
    worst["|r_ij|^2"] = check("|r_ij|^2", np.abs(r) ** 2, np.abs(r_ref) ** 2, tol)
    R_s = np.abs(r_ref[:, 0, 1]) ** 2 + np.abs(r_ref[:, 1, 1]) ** 2
    R_p = np.abs(r_ref[:, 0, 0]) ** 2 + np.abs(r_ref[:, 1, 0]) ** 2
    worst["R_s"] = check("reflected power, s incidence", out["Rs"][lanes], R_s, tol)
    worst["R_p"] = check("reflected power, p incidence", out["Rp"][lanes], R_p, tol)
    # energy: the local model's transmitted power against 1 - the reference reflectance
    worst["T_s"] = check("transmitted power (1 - R_s), s incidence", out["Ts"][lanes], 1 - R_s, tol)
    worst["T_p"] = check("transmitted power (1 - R_p), p incidence", out["Tp"][lanes], 1 - R_p, tol)
    worst["stokes"] = check("reflected Stokes vector", out["stokes_r"][:, lanes].T,
                            reference_stokes(r_ref).T, 4 * tol)
    return failures, worst


@pytest.mark.parametrize("n_ambient", AMBIENTS)
@pytest.mark.parametrize("substrate", list(SUBSTRATES))
def test_reflection_matches_pyelli(n_ambient, substrate):
    """Jones matrix, |r_ij|^2, s/p reflected and transmitted powers and Stokes, ~3300 lanes.

    Lanes in total internal reflection with both transmitted waves evanescent are
    left to :func:`test_total_internal_reflection_both_evanescent` (known failure).
    """
    sub = SUBSTRATES[substrate]
    rng = np.random.default_rng(1000 * list(SUBSTRATES).index(substrate) + int(10 * n_ambient))
    R, theta = orientations(rng, 3000)
    _, _, n_ev = reference(n_ambient, substrate_tensor(sub, R), theta)
    lanes = n_ev < 2
    failures, worst = _compare(n_ambient, sub, R, theta, lanes)
    assert not failures, "\n".join(failures) + f"\nworst differences: {worst}"


def test_total_internal_reflection_both_evanescent():
    """Ambient n = 1.5 over the (1.3, 1.4, 1.5) crystal, only the lanes where both transmitted waves are
    evanescent. (It needs the evanescent roots of biaxial media polished on the sheet function: from
    the Booker quartic alone they are ~200 ulp off and r misses by up to 1.1e-12.)"""
    sub = BIAXIAL
    rng = np.random.default_rng(7)
    ang = rng.uniform(0, [360, 180, 360], size=(6000, 3))
    R = euler_matrices(ang)
    theta = rng.uniform(60, 85, len(R))
    _, _, n_ev = reference(1.5, substrate_tensor(sub, R), theta)
    lanes = n_ev == 2
    assert lanes.sum() > 500
    failures, worst = _compare(1.5, sub, R, theta, lanes)
    assert not failures, "\n".join(failures) + f"\nworst differences: {worst}"


# Cases where complex Newton iteration can miss the Booker quartic's roots (both transmitted waves
# evanescent; in brackets what a missed root gives), ambient n = 1.5 over the (1.3, 1.4, 1.5)
# crystal, normal z, incidence in the x-z plane:
TIR_REGRESSIONS = [
    # n_alpha axis (1, 1, 0)/sqrt2, n_beta along the normal, n_gamma (1, -1, 0)/sqrt2;
    # exact k_z = +-0.0926740 + 0.1745189i; Newton started on the symmetry line Re q = 0 stays there
    # (q = 9e-14 - 0.734i and a real q ~ 0: reflected R_s = 40.04).
    dict(euler=(45.0, 90.0, 0.0), theta=70.0),
    # axes n_alpha (0.556670, 0.663414, 0.5), n_beta (-0.321394, -0.383022, 0.866025),
    # n_gamma (0.766044, -0.642788, 0); exact k_z = 0.1206481 + 0.6631736i and -0.0613103 + 0.4676825i
    # (k_z = 0.1546 + 0.8219i and a real 0.1417: reflected R_s = 0.123, R_p = 0.901).
    dict(euler=(50.0, 90.0, 30.0), theta=85.0),
    # (off by 1.5e-4 in r, R_s by 3e-4)
    dict(euler=(44.5883, 93.3978, 25.4772), theta=80.0589),
    dict(euler=(90.0, 130.0, 80.0), theta=70.0),     # (R_s 1.0095)
    dict(euler=(80.0, 80.0, 0.0), theta=85.0),       # (R_p 1.00018)
]
MINIMAL_TIR = TIR_REGRESSIONS[1]


def test_tir_regressions():
    """Total internal reflection: R = 1 for s and p exactly (energy, no transmitted flux), and the
    Jones matrix of pyElli to 1e-11 (well above the 1e-12 precision shortfall above)."""
    R = euler_matrices(np.array([c["euler"] for c in TIR_REGRESSIONS]))
    theta = np.array([c["theta"] for c in TIR_REGRESSIONS])
    r_ref, _, n_ev = reference(1.5, substrate_tensor(BIAXIAL, R), theta)
    assert np.all(n_ev == 2)
    out = local(1.5, BIAXIAL, R, theta)
    np.testing.assert_allclose(out["Rs"], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["Rp"], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["r"], r_ref, rtol=0, atol=1e-11)


def _berreman_mp(eps_sub, kx, n_ambient, digits=40):
    """Reflection Jones matrix, (p, s) order, from Berreman's Delta matrix in mpmath at ``digits`` digits.

    Same formulation as pyElli (Delta, isotropic ambient, r = T_rt T_it^-1), independent
    arithmetic: mp.eig, transmitted waves by flux (propagating) or decay (evanescent).
    """
    mp = pytest.importorskip("mpmath")
    with mp.workdps(digits):
        # symmetrized: the float64 tensor is symmetric only to rounding, which would give
        # evanescent waves a flux ~1e-18 at 40 digits
        e = mp.matrix([[(mp.mpf(float(eps_sub[i, j].real)) + mp.mpf(float(eps_sub[j, i].real))) / 2
                        for j in range(3)] for i in range(3)])
        k, z, o = mp.mpf(float(kx)), mp.mpf(0), mp.mpf(1)
        D = mp.matrix([
            [-k * e[2, 0] / e[2, 2], -k * e[2, 1] / e[2, 2], z, o - k ** 2 / e[2, 2]],
            [z, z, -o, z],
            [e[1, 2] * e[2, 0] / e[2, 2] - e[1, 0], k ** 2 - e[1, 1] + e[1, 2] * e[2, 1] / e[2, 2], z,
             k * e[1, 2] / e[2, 2]],
            [e[0, 0] - e[0, 2] * e[2, 0] / e[2, 2], e[0, 1] - e[0, 2] * e[2, 1] / e[2, 2], z,
             -k * e[0, 2] / e[2, 2]]])
        q, V = mp.eig(D)
        fwd = []
        for i in range(4):
            Sz = mp.re(V[0, i] * mp.conj(V[3, i]) - V[1, i] * mp.conj(V[2, i]))
            nrm = sum(abs(V[j, i]) ** 2 for j in range(4))
            if abs(Sz) > mp.mpf(10) ** -10 * nrm:
                if Sz > 0:
                    fwd.append(i)
            elif mp.im(q[i]) > 0:
                fwd.append(i)
        assert len(fwd) == 2
        L = mp.matrix(4, 4)
        for c, i in zip((0, 2), fwd):
            for j in range(4):
                L[j, c] = V[j, i]
        n = mp.mpf(n_ambient)
        cos = mp.sqrt(1 - (k / n) ** 2)
        Li = mp.matrix([[0, 1, -1 / cos / n, 0], [0, 1, 1 / cos / n, 0],
                        [1 / cos, 0, 0, 1 / n], [-1 / cos, 0, 0, 1 / n]]) * mp.mpf(0.5)
        m = Li * L
        t_it = mp.matrix([[m[2, 2], m[2, 0]], [m[0, 2], m[0, 0]]])
        t_rt = mp.matrix([[m[3, 2], m[3, 0]], [m[1, 2], m[1, 0]]])
        r = t_rt * mp.inverse(t_it)
        return np.array([[complex(r[i, j]) for j in range(2)] for i in range(2)])


def test_reference_against_40_digit_berreman():
    """The float64 reference is right to ~1e-15 where it matters: propagating, one and two evanescent
    transmitted waves (the hard set above, the minimal case), and near a critical angle."""
    rng = np.random.default_rng(11)
    ang = np.concatenate([rng.uniform(0, [360, 180, 360], size=(9, 3)), [MINIMAL_TIR["euler"]]])
    theta = np.concatenate([[10, 40, 70], [75, 80, 85], [62, 66, 82.3], [MINIMAL_TIR["theta"]]])
    R = euler_matrices(ang)
    for n_ambient, sub in ((1.5, BIAXIAL), (1.5, CALCITE), (1.0, ARAGONITE)):
        eps_sub = substrate_tensor(sub, R)
        r_ref, gap, _ = reference(n_ambient, eps_sub, theta)
        kx = n_ambient * np.sin(np.deg2rad(theta))
        for i in range(len(R)):
            r_mp = _berreman_mp(eps_sub[i], kx[i], n_ambient)
            tol = 64 * EPS * (1 + gap[i] ** -2)
            assert np.max(np.abs(r_ref[i] - r_mp)) <= tol, (n_ambient, sub, ang[i], theta[i])


def test_degenerate_transmitted_pair():
    """Normal incidence along the optic axis (calcite) and along a binormal (both biaxials).

    The two transmitted waves share k (any basis of their plane is an eigen-pair);
    the reflection must not depend on that choice.
    """
    for n_ambient in AMBIENTS:
        for sub in (CALCITE, BIAXIAL, ARAGONITE):
            R0 = np.eye(3) if sub[0] == "uniaxial" else binormal_to_normal(sub)
            # spun about the lab z axis (the normal), which keeps the axis along the normal
            R = np.array([elli.rotation_euler(spin, 0, 0) @ R0 for spin in (0.0, 23.0, 60.0)])
            theta = np.zeros(len(R))
            failures, worst = _compare(n_ambient, sub, R, theta, np.ones(len(R), bool))
            assert not failures, "\n".join(failures)


def test_batched_reference_is_pyelli():
    """The batched reference is pyElli's public API with only the transmitted-wave choice replaced,
    and unmodified pyElli agrees with it wherever its own eigenvalue sort picks the transmitted waves.
    """
    rng = np.random.default_rng(3)
    agreed = 0
    for n_ambient in AMBIENTS:
        for sub in SUBSTRATES.values():
            ang = rng.uniform(0, [360, 180, 360], size=(8, 3))
            R = euler_matrices(ang)
            theta = rng.uniform(0, 85, len(R))
            eps_sub = substrate_tensor(sub, R)
            r_ref, _, _ = reference(n_ambient, eps_sub, theta)
            kx = n_ambient * np.sin(np.deg2rad(theta)) + 0j
            q, _, forward, _ = transmitted_modes(Solver4x4.build_delta_matrix(kx, eps_sub))
            pyelli_pick = np.lexsort((-np.real(q), -np.imag(q)))[:, :2]  # as in pyElli 0.23.1
            for i in range(len(R)):
                fixed = pyelli_public(n_ambient, sub, R[i], theta[i], solver=FixedModeSolver)
                np.testing.assert_allclose(fixed, r_ref[i], rtol=0, atol=1e-15)
                if np.all(forward[i, pyelli_pick[i]]):
                    plain = pyelli_public(n_ambient, sub, R[i], theta[i])
                    np.testing.assert_allclose(plain, r_ref[i], rtol=0, atol=1e-13)
                    agreed += 1
    assert agreed >= 10  # the comparison with unmodified pyElli actually ran
