r"""Thin-plate coherent model: conoscopic figures and interference colours (Debelov & Kozlov §4.2).

A plate between polarizers in converging light. For every direction of the
conoscope sensor and every wavelength, a plane wave polarized by the polarizer
crosses a stack of plane-parallel layers (a bare crystal plate, or a
petrographic thin section: cover glass, balsam, crystal, balsam, slide). At
every interface the **local model** (:mod:`crystalbox.renderer.localmodel`, the
one the renderer runs and the numerical suite verifies) gives the transmitted
waves, their amplitudes and their normal wave-vector components ``q``; there is
no second copy of Fresnel or eigenwave physics here.

Model
-----
* **Tangential matching.** All waves of one incident direction share the
  tangential wave vector ``k_t`` (``|k_t| = s = sin θ`` in air), so each wave in
  a layer is fixed by its sheet (fast/slow) and the layers' waves recombine
  exactly at the faces.
* **Field transfer.** In a layer the light is a sum of eigenwaves, each a
  complex amplitude times its unit field ``E`` (the local model's
  ``Wave.E``). Entering the next interface, each eigenwave is the incident wave
  of one local-model solve: an isotropic layer's field is split on the solve's
  incident basis ``e1, e2`` (``c_b = E · e_b``), an anisotropic layer's wave is
  the incident mode (its sheet) with ``c = E · E_inc`` (±1 times its amplitude:
  the two solves may pick opposite signs for the same unit field). The
  transmitted field is ``Σ_b c_b a_w[b] E_w`` (``a_w``: ``Wave.amplitudes``, the
  coefficients of the unit fields for a unit incident field).
* **Propagation.** Through a layer of thickness ``d`` a wave gains the phase
  ``exp(i k0 k·Δr) = exp(-i k0 q d)`` (``Δr = -d N`` from the entry to the exit
  face at the same lateral point, ``N`` the face normal towards the incident
  side, ``k0 = 2π/λ``); an evanescent ``q`` decays. The waves of one sheet from
  different branches share ``k`` and are summed, so a layer never holds more
  than two waves.
* **Coherent recombination.** Waves reaching the same isotropic medium are
  summed as fields: the exit field in air is the coherent sum of the
  eigenwaves' contributions, which the analyzer then projects.
* **Polarizers** are ideal and sit in the collimated beams; the aplanatic
  condenser and objective map their axis onto each direction keeping the s and
  p components (Richards & Wolf 1959; :func:`transverse`), so crossed
  polarizers extinguish exactly without a specimen and the analyzer passes
  ``|E · a_k|²``. (A bare sheet in the converging beam, ``normalize(a − (a·k̂)k̂)``,
  would leak about 60 % at 69° along the diagonals.)
* **Transmittance** ``T(λ)`` is the power through the analyzer relative to the
  power the polarizer passes (the exit and entry media are the same ambient
  medium in the same direction, so the power ratio is ``|E_out · a_t|²``).

Left out (stated): lateral walk-off (the plate is far thinner than a pixel's
footprint, so the eigenwaves overlap at the exit face: a plane-wave model),
multiple reflections inside the stack (single-pass transmission; each
reflected fraction is a few per cent and its interference fringes wash out
over the wavelength band), absorption.

Colour: ``T(λ)`` integrated against the illuminant and the CIE 1931 2°
observer (:func:`crystalbox.colour.cmfs`), trapezoid rule over the wavelengths given,
normalised so the illuminant itself has ``Y = 1``; linear sRGB by
:func:`crystalbox.colour.xyz_to_linear_srgb`.
Sørensen 2013 (Eur. J. Mineral. 25:5–10) computes the Michel-Lévy chart the
same way from ``I = sin²(2τ) sin²(πΓ/λ)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..colour import cmfs, xyz_to_linear_srgb
from ..errors import UserError
from .spectral import trapezoid_weights

#: lanes (directions × wavelengths) solved in one Dr.Jit pass (bounds memory)
CHUNK_LANES = 1 << 18

# ----------------------------------------------------------------------------- stack

@dataclass(frozen=True)
class StackLayer:
    """One layer: a :class:`crystalbox.optics.Medium` and its thickness (mm).

    ``thickness_mm`` may be a float or an array with one value per direction
    (a wedge or a strip of retardations).
    """

    name: str
    medium: object
    thickness_mm: object


def stack_from_plate(plate, *, isotropic_layers: bool = True) -> list[StackLayer]:
    """The layers of a :class:`crystalbox.scenes.model.Plate`, top first."""
    layers = plate.layers if isotropic_layers else plate.without_isotropic_layers().layers
    if not layers:
        raise UserError(f"plate {plate.name!r} has no layers left", field="plates.layers")
    return [StackLayer(layer.name, layer.medium, float(layer.thickness_mm)) for layer in layers]


def _sorted_indices(medium, wl_nm: np.ndarray):
    """(n per lane-wavelength ascending (3, L), axes rows sorted likewise) for the local model."""
    n = np.array([np.broadcast_to(np.asarray(x, float), wl_nm.shape)
                  for x in medium.principal_indices(wl_nm)])  # (3, L)
    ref = n[:, len(wl_nm) // 2]
    perm = np.argsort(ref, kind="stable")
    axes = np.asarray(getattr(medium, "axes", np.eye(3)), float)
    return n[perm], axes[perm]


def transmitted_field(layers, ambient, directions, wavelengths_nm, polarizer_axis, normal, *,
                      precision: str = "float64", chunk: int = CHUNK_LANES) -> np.ndarray:
    """Complex exit field for a unit polarized incident field, ``(M, L, 3)`` (or ``(K, M, L, 3)``).

    Parameters
    ----------
    layers : list of :class:`StackLayer`, in the order the light meets them
        (top first for light travelling against ``normal``)
    ambient : Medium on both sides (isotropic)
    directions : (M, 3) unit wave normals of the light in the ambient medium
        (the same before and after the plate, which is plane-parallel)
    wavelengths_nm : (L,) vacuum wavelengths
    polarizer_axis : world transmission axis of the polarizer, or a (K, 3) array of
        axes: the interface solves are shared and one exit field per axis returned
    normal : plate normal; the light must travel against it (``d · normal < 0``)

    Returns
    -------
    E : (M, L, 3) complex128, the field in the ambient medium behind the plate
        (world frame); ``|E · a|²`` is the power through an analyzer ``a``
        relative to the power behind the polarizer.
    """
    from ..jit import aligned, drjit, precision as get_precision

    dr = drjit()
    from .localmodel import cmath as cm
    from . import localmodel as itf

    P = get_precision(precision)
    F = P.Float
    d = np.asarray(directions, float).reshape(-1, 3)
    wl = np.atleast_1d(np.asarray(wavelengths_nm, float))
    M, L = len(d), len(wl)
    N = np.asarray(normal, float)
    N = N / np.linalg.norm(N)
    if np.any(d @ N >= 0):
        raise UserError("every direction must travel against the plate normal (into the plate's top face)",
                        field="camera.axis")
    if ambient.kind != "isotropic":
        raise UserError("the medium around the plate must be isotropic", field="box.medium")
    p_all = np.asarray(polarizer_axis, float)
    single = p_all.ndim == 1
    p_all = np.atleast_2d(p_all)
    K = len(p_all)
    media = [ambient] + [layer.medium for layer in layers] + [ambient]
    sorted_media = [_sorted_indices(m, wl) for m in media]
    thick = [np.broadcast_to(np.asarray(layer.thickness_mm, float), (M,)) * 1e6 for layer in layers]  # nm

    out = np.zeros((K, M, L, 3), complex)
    # lanes: direction-major (lane = m * L + l)
    m_per_chunk = max(1, chunk // L)
    for m0 in range(0, M, m_per_chunk):
        m1 = min(M, m0 + m_per_chunk)
        dm = np.repeat(d[m0:m1], L, axis=0)
        wlm = np.tile(wl, m1 - m0)
        k0 = F(aligned(2 * math.pi / wlm))
        Nv = tuple(F(float(x)) for x in N)
        s_in = tuple(F(aligned(dm[:, i])) for i in range(3))
        # polarizer: transmission axis made transverse to the wave normal
        E0 = []
        for p in p_all:
            pt = transverse(p, dm, N)
            E0.append(cm.cv(tuple(F(aligned(pt[:, i])) for i in range(3))))

        def med_arrays(i):
            n, axes = sorted_media[i]
            iso = media[i].kind == "isotropic"
            nn = [F(aligned(np.tile(n[j], m1 - m0))) for j in range(3)]
            ax = tuple(tuple(float(x) for x in axes[j]) for j in range(3))
            return itf.medium(P, nn, ax, isotropic=iso)

        cur = med_arrays(0)
        # branches: (field C-vector, wave normal, sheet (None: isotropic), q)
        branches = [(E0, s_in, None, None)]
        for i in range(1, len(media)):
            nxt = med_arrays(i)
            new = {}
            for fields, wn, sheet, _ in branches:
                if sheet is None:
                    sol = itf.solve(P, cur, nxt, Nv, wn)
                    basis = [cm.cv_re(Eb) for Eb in sol.incident_E]
                else:
                    sol = itf.solve(P, cur, nxt, Nv, wn, mode=sheet)
                    basis = [cm.cv_re(sol.incident_E[0])]
                for slot in ("fast", "slow"):
                    w = sol.wave("transmitted", slot)
                    contribs = []
                    for f in fields:
                        amp = None
                        for b, a in zip(basis, w.amplitudes):
                            t = cm.cv_dot_real(f, b) * a
                            amp = t if amp is None else amp + t
                        contribs.append(cm.cv_scale(w.E, amp))
                    key = "iso" if nxt.isotropic is True else slot
                    if key in new:
                        f0, wn0, sh0, q0 = new[key]
                        new[key] = ([cm.cv_add(a, b) for a, b in zip(f0, contribs)], wn0, sh0, q0)
                    else:
                        new[key] = (contribs, w.wave_normal, None if key == "iso" else w.sheet, w.q)
            if i < len(media) - 1:
                # through layer i: exp(-i k0 q d), q < 0 for waves leaving the face downwards
                dnm = F(aligned(np.repeat(thick[i - 1][m0:m1], L)))
                for key, (fv, wn, sheet, q) in list(new.items()):
                    arg = -k0 * dnm * q.re
                    mag = dr.exp(k0 * dnm * q.im)
                    ph = cm.C(mag * dr.cos(arg), mag * dr.sin(arg))
                    new[key] = ([cm.cv_scale(f, ph) for f in fv], wn, sheet, q)
            branches = [new[k] for k in sorted(new)]
            cur = nxt
        (exit_fields, _, _, _), = branches
        dr.eval([[(c.re, c.im) for c in f] for f in exit_fields])
        for kk, f in enumerate(exit_fields):
            arr = np.stack([np.asarray(c.re, float) + 1j * np.asarray(c.im, float) for c in f], -1)
            out[kk, m0:m1] = arr.reshape(m1 - m0, L, 3)
    return out[0] if single else out


def transverse(axis, directions, system_axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Field direction of a polarizer with transmission ``axis`` for each ray ``directions`` (M, 3).

    The polarizer sits in the collimated beam and an aplanatic condenser (and the
    objective, for the analyzer) maps it onto each direction keeping its s and p
    components (Richards & Wolf 1959): with ``φ̂`` azimuthal and ``r̂`` radial about
    ``system_axis``, ``E = (a·φ̂) φ̂ + (a·r̂) normalize(r̂ − (r̂·k̂) k̂)``. Crossed
    polarizers then extinguish exactly without a specimen; on the axis ``E = a``.
    """
    a = np.asarray(axis, float)
    z = np.asarray(system_axis, float)
    z = z / np.linalg.norm(z)
    d = np.asarray(directions, float).reshape(-1, 3)
    rad = d - (d @ z)[:, None] * z
    rn = np.linalg.norm(rad, axis=1, keepdims=True)
    on_axis = rn[:, 0] < 1e-12
    r_hat = rad / np.where(rn > 0, rn, 1.0)
    phi_hat = np.cross(z, r_hat)
    p_hat = r_hat - (r_hat * d).sum(1, keepdims=True) * d
    p_hat /= np.where(on_axis[:, None], 1.0, np.linalg.norm(p_hat, axis=1, keepdims=True))
    E = (phi_hat @ a)[:, None] * phi_hat + (r_hat @ a)[:, None] * p_hat
    E[on_axis] = a - (d[on_axis] @ a)[:, None] * d[on_axis]
    return E / np.linalg.norm(E, axis=1, keepdims=True)


def analyzer_power(E: np.ndarray, analyzer_axis, directions, system_axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``|E · a_k|²`` (M, L) for the exit fields ``E`` (M, L, 3), ``a_k`` from :func:`transverse`."""
    at = transverse(analyzer_axis, directions, system_axis)
    return np.abs(np.einsum("mlk,mk->ml", E, at)) ** 2


def stokes_basis(directions, right, up) -> tuple[np.ndarray, np.ndarray]:
    """``(e1, e2)`` (M, 3) each: the crystal tracer's Stokes frame for light travelling along
    ``directions`` into the camera: ``e1`` = image ``right`` made transverse to the ray (image
    ``up`` where the ray runs along ``right``), ``e2 = k × e1`` (image up at the centre)."""
    d = np.asarray(directions, float).reshape(-1, 3)

    def transverse_to(v):
        v = np.asarray(v, float)
        return v - (d @ v)[:, None] * d

    e1 = transverse_to(right)
    n = np.linalg.norm(e1, axis=1, keepdims=True)
    e1 = np.where(n > 1e-6, e1, transverse_to(up))
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(d, e1)


def field_stokes(E: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
    """Stokes vectors (M, L, 4) of the fields ``E`` (M, L, 3) on the frame ``(e1, e2)`` (M, 3).

    The interface protocol's convention (docs/interface-protocol.md; time dependence
    exp(−iωt)): with ``E1 = E · e1``, ``E2 = E · e2``: S0 = |E1|² + |E2|², S1 = |E1|² − |E2|²,
    S2 = 2 Re(E1* E2), S3 = 2 Im(E1* E2); S0 is the power relative to the incident field's.
    """
    E1 = np.einsum("mlk,mk->ml", E, e1)
    E2 = np.einsum("mlk,mk->ml", E, e2)
    c = np.conj(E1) * E2
    return np.stack([np.abs(E1) ** 2 + np.abs(E2) ** 2, np.abs(E1) ** 2 - np.abs(E2) ** 2,
                     2 * c.real, 2 * c.imag], -1)


# ----------------------------------------------------------------------------- colour

def illuminant_spd(name: str, wavelengths_nm) -> np.ndarray:
    """Relative spectral power of a CIE illuminant (``'D65'``, ``'A'``, ``'E'``, ...) at ``wavelengths_nm``."""
    wl = np.asarray(wavelengths_nm, float)
    if name == "E":
        return np.ones_like(wl)
    import colour

    if name not in colour.SDS_ILLUMINANTS:
        raise UserError(f"unknown illuminant {name!r}; expected E, D65, A or another CIE illuminant",
                        field="lamps.spectrum")
    sd = colour.SDS_ILLUMINANTS[name]
    return np.interp(wl, np.asarray(sd.wavelengths, float), np.asarray(sd.values, float))


def spectra_to_xyz(T: np.ndarray, wavelengths_nm, illuminant: str = "D65") -> np.ndarray:
    """``XYZ = Σ_k w_k S(λ_k) T(λ_k) x̄(λ_k) / Σ_k w_k S(λ_k) ȳ(λ_k)`` (the illuminant has Y = 1).

    ``T``: (..., L) transmittance spectra; returns (..., 3).
    """
    wl = np.asarray(wavelengths_nm, float)
    w = trapezoid_weights(wl) * illuminant_spd(illuminant, wl)
    xb = cmfs(wl)
    wx = w[:, None] * xb
    return np.asarray(T) @ wx / float(wx[:, 1].sum())


# ----------------------------------------------------------------------------- conoscope

@dataclass
class ConoscopeImage:
    """A conoscopic figure: per-pixel spectra and colour.

    ``T``: (H, W, L) transmittance through the analyzer (0 outside the field);
    ``T_turns``: (K, H, W, L), one per turn of the polarizer-analyzer pair
    (``turns_deg``; ``T = T_turns[0]``); ``T_parallel``: with the analyzer
    parallel to the polarizer (first turn), when asked for; ``xyz``, ``rgb``
    (linear sRGB): (H, W, 3) of ``T``; ``valid``: pixels inside r_max; ``stokes``, when
    asked for: (H, W, 4) Stokes vectors of the light before the analyzer (behind the plate,
    first turn) on :func:`stokes_basis`, each component's spectrum integrated as ``Y`` is
    (:func:`spectra_to_xyz`), so relative to the light behind the polarizer (Y = 1).
    """

    T: np.ndarray
    wavelengths_nm: np.ndarray
    valid: np.ndarray
    directions: np.ndarray
    xyz: np.ndarray
    rgb: np.ndarray
    T_turns: np.ndarray
    turns_deg: tuple
    illuminant: str
    T_parallel: np.ndarray | None = None
    settings: dict = field(default_factory=dict)
    stokes: np.ndarray | None = None

    @property
    def luminance(self) -> np.ndarray:
        return self.xyz[..., 1]

    def isogyre_free(self) -> np.ndarray:
        """Luminance of ``T`` summed over the pair turned by 0° and 45° (needs both turns).

        For a retarder of phase difference δ whose eigen-directions make τ with the
        polarizer, crossed polarizers pass sin²(2τ) sin²(δ/2); turning the pair by
        45° gives cos²(2τ) sin²(δ/2), so the sum is sin²(δ/2): the isochromes without
        the isogyres, a map that turns rigidly with the crystal.
        """
        turns = [float(t) % 180.0 for t in self.turns_deg]
        if 0.0 not in turns or 45.0 not in turns:
            raise ValueError("isogyre_free needs turns_deg to contain 0 and 45")
        T = self.T_turns[turns.index(0.0)] + self.T_turns[turns.index(45.0)]
        return spectra_to_xyz(T, self.wavelengths_nm, self.illuminant)[..., 1]


def _turn_z(v, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R @ np.asarray(v, float)


def conoscope_image(scene, *, resolution: int | tuple[int, int] | None = None, wavelengths_nm=None,
                    isotropic_layers: bool = True, turns_deg=(0.0,), parallel: bool = False,
                    illuminant: str | None = None, precision: str = "float64",
                    stokes: bool = False) -> ConoscopeImage:
    """Render a conoscopy scene (one coherent plate, a polarizer, an analyzer, a conoscope camera).

    ``resolution``: square image side in pixels, or ``(width, height)`` (default: the scene's);
    ``wavelengths_nm``: default the scene's fixed set; ``isotropic_layers=False``
    keeps only the anisotropic layers (the paper: the cover glass, balsam and
    slide may be neglected); ``turns_deg``: turn the polarizer and the analyzer
    together about the plate normal by each of these angles (one image each,
    the interface solves shared); ``parallel``: also the parallel-analyzer spectra;
    ``stokes``: also the Stokes vectors of the light before the analyzer.
    """
    from ..scenes.model import ConoscopeCamera

    where = str(scene.path) if getattr(scene, "path", None) else None
    cam = scene.camera
    if not isinstance(cam, ConoscopeCamera):
        raise UserError(f"the thin-plate model renders conoscope cameras, got {cam.kind!r}",
                        file=where, field="camera.kind")
    coherent = [p for p in scene.plates if p.coherent]
    if len(coherent) != 1:
        raise UserError(f"expected one plate with coherent = true, got {len(coherent)}", file=where,
                        field="plates")
    plate = coherent[0]
    roles = {p.role: p for p in scene.polarizers}
    if "polarizer" not in roles or "analyzer" not in roles:
        raise UserError("a conoscope needs a polarizer and an analyzer", file=where, field="polarizers")
    normal = plate.normal
    turns = tuple(float(t) for t in turns_deg)
    p_axes = [_turn_z(roles["polarizer"].transmission_axis, t) for t in turns]
    a_axes = [_turn_z(roles["analyzer"].transmission_axis, t) for t in turns]
    if resolution is not None:
        from dataclasses import replace

        w, h = (resolution, resolution) if np.isscalar(resolution) else resolution
        cam = replace(cam, width_px=int(w), height_px=int(h))
    dirs, valid = cam.pixel_directions()  # specimen -> observer: the light's direction
    if wavelengths_nm is None:
        wavelengths_nm = scene.render.spectral.wavelengths_nm or (scene.render.spectral.reference_nm,)
    wl = np.atleast_1d(np.asarray(wavelengths_nm, float))
    if illuminant is None:
        spec = scene.lamps[0].spectrum if scene.lamps else "E"
        illuminant = spec if isinstance(spec, str) else "E"
    d_valid = dirs[valid]
    layers = stack_from_plate(plate, isotropic_layers=isotropic_layers)
    if np.any(d_valid @ normal > 0):
        normal = -normal  # light from below: it meets the layers bottom first
        layers = layers[::-1]
    E = transmitted_field(layers, scene.ambient, d_valid, wl, np.array(p_axes), normal,
                          precision=precision)
    H, W = valid.shape
    T_turns = np.zeros((len(turns), H, W, len(wl)))
    for k in range(len(turns)):
        T_turns[k][valid] = analyzer_power(E[k], a_axes[k], d_valid, normal)
    Tp = None
    if parallel:
        Tp = np.zeros((H, W, len(wl)))
        Tp[valid] = analyzer_power(E[0], p_axes[0], d_valid, normal)
    xyz = spectra_to_xyz(T_turns[0], wl, illuminant)
    S = None
    if stokes:
        e1, e2 = stokes_basis(d_valid, cam.right, cam.up)
        S = np.zeros((H, W, 4))
        S[valid] = np.moveaxis(spectra_to_xyz(np.moveaxis(field_stokes(E[0], e1, e2), -1, 0),
                                              wl, illuminant)[..., 1], 0, -1)
    settings = {"model": "thin-plate coherent (crystalbox.renderer.thinplate)", "resolution": [W, H],
                "wavelengths_nm": wl.tolist(), "illuminant": illuminant,
                "isotropic_layers": isotropic_layers, "turns_deg": list(turns),
                "polarizer_axis": [float(x) for x in p_axes[0]],
                "analyzer_axis": [float(x) for x in a_axes[0]], "numerical_aperture": float(cam.na),
                "layers": [[lay.name, lay.medium.material.name, float(np.max(lay.thickness_mm))]
                           for lay in layers],
                "precision": precision}
    return ConoscopeImage(T_turns[0], wl, valid, dirs, xyz, xyz_to_linear_srgb(xyz), T_turns, turns,
                          illuminant, Tp, settings, S)


def conoscope_directions(cam, x, y) -> np.ndarray:
    """Directions (…, 3) of image points ``x`` (right), ``y`` (up) in pixels from the centre.

    The conoscope's mapping ``sin θ = NA r / r_max`` at any (sub-pixel) point, for
    zoomed re-renders about a feature; ``r_max`` = half the smaller image side.
    """
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    r_max = min(cam.width_px, cam.height_px) / 2
    r = np.hypot(x, y)
    s = np.clip(cam.na * r / r_max, 0, 1)
    phi = np.arctan2(y, x)
    c = np.sqrt(1 - s**2)
    return (c[..., None] * cam.axis + (s * np.cos(phi))[..., None] * cam.right
            + (s * np.sin(phi))[..., None] * cam.up)


def crossed_spectra(scene, directions, wavelengths_nm, *, turns_deg=(0.0,), isotropic_layers=True,
                    precision="float64") -> np.ndarray:
    """Crossed-polarizer transmittance (K, M, L) of ``scene``'s plate for arbitrary directions."""
    plate = [p for p in scene.plates if p.coherent][0]
    roles = {p.role: p for p in scene.polarizers}
    normal = plate.normal
    layers = stack_from_plate(plate, isotropic_layers=isotropic_layers)
    d = np.asarray(directions, float).reshape(-1, 3)
    if np.any(d @ normal > 0):
        normal, layers = -normal, layers[::-1]
    p_axes = [_turn_z(roles["polarizer"].transmission_axis, t) for t in turns_deg]
    a_axes = [_turn_z(roles["analyzer"].transmission_axis, t) for t in turns_deg]
    E = transmitted_field(layers, scene.ambient, d, wavelengths_nm, np.array(p_axes), normal,
                          precision=precision)
    return np.stack([analyzer_power(E[k], a_axes[k], d, normal) for k in range(len(turns_deg))])
