r"""Measurements on rendered images for the visual tests (Debelov & Kozlov §4.1, §4.2).

Plain functions over NumPy images; each returns numbers a test compares with
theory. Image convention (the conoscope of :class:`crystalbox.scenes.model.ConoscopeCamera`
and the screen camera): row ``i``, column ``j``; pixel centre at image coordinates
``x = j + 0.5 - W/2`` (right), ``y = H/2 - (i + 0.5)`` (up); azimuths are measured
from image right towards image up.

* :func:`dark_ring_radii` -- radii of the dark isochromes of a monochromatic
  figure: local minima of the azimuthally binned profile (away from the
  isogyres), each refined by a least-squares parabola through the pixels near it.
* :func:`retardation_ring_radii` -- the closed form they are compared with:
  ``Γ(s) = d [√(n_o² − s²) − (n_o/n_e) √(n_e² − s²)] = m λ``, ``r = r_max s / NA``.
* :func:`local_minima_subpixel` -- isolated dark points (melatopes), refined by a
  paraboloid fit on the pixels around each.
* :func:`mallard_separation` -- Mallard's law ``D = K sin E``, ``sin E = n_β sin V``
  with ``K = 2 r_max / NA`` for this conoscope.
* :func:`rotation_between` -- the angle that turns image A into image B about the
  image centre: polar resampling, circular cross-correlation over azimuth
  (FFT), parabolic peak refinement.
* :func:`ring_profile` / :func:`measure_ring` -- the screen image of internal
  conical refraction: ring centre, the two bright rings and the dark ring
  between them, the offset direction from the pinhole's axis.
* :func:`conical_ring_expected` -- the closed form: for the wave normal along
  a binormal, each polarization ``D(ψ) ⊥ s`` gives the ray
  ``t ∝ E × (s × E)``, ``E = η D`` (Born & Wolf §15.3.4); the rays' exit points on
  a plate of thickness ``d`` form the ring (diameter ``d tan χ``).
"""
from __future__ import annotations

import math

import numpy as np


def pixel_polar(shape):
    """(r, phi) of every pixel centre (pixels, radians from image right towards up)."""
    H, W = shape
    x = np.arange(W) + 0.5 - W / 2
    y = H / 2 - (np.arange(H) + 0.5)
    xx, yy = np.meshgrid(x, y)
    return np.hypot(xx, yy), np.arctan2(yy, xx)


# ----------------------------------------------------------------------------- isochromes

def retardation(s, d_nm, n_o, n_e):
    """Γ(s) (nm) of a uniaxial plate cut perpendicular to the optic axis: the o and e path difference."""
    s = np.asarray(s, float)
    return d_nm * (np.sqrt(n_o**2 - s**2) - (n_o / n_e) * np.sqrt(n_e**2 - s**2))


def retardation_ring_radii(d_nm, n_o, n_e, wavelength_nm, na, r_max, s_limit=None):
    """Image radii (pixels) of the dark rings Γ(s) = m λ, m = 1, 2, ... inside ``s_limit`` (default NA)."""
    from scipy.optimize import brentq

    s_limit = na if s_limit is None else s_limit
    out = []
    m = 1
    g_max = float(retardation(s_limit, d_nm, n_o, n_e))
    while m * wavelength_nm < g_max:
        s = brentq(lambda x: float(retardation(x, d_nm, n_o, n_e)) - m * wavelength_nm, 0.0, s_limit,
                   xtol=1e-14)
        out.append(r_max * s / na)
        m += 1
    return np.array(out)


def dark_ring_radii(T, *, r_max=None, min_sin2phi=0.7, bin_px=0.5, window=0.22):
    """Radii (pixels) of the dark rings of a monochromatic conoscopic figure ``T`` (H, W).

    Uses the pixels away from the isogyres (``|sin 2φ| >= min_sin2phi`` with the
    polarizers along the image axes), each normalised by ``sin² 2φ``. Minima of
    the binned profile are refined by a parabola fitted to the pixels within
    ``window`` times the local ring spacing; the centre (r = 0) is not a ring.
    """
    T = np.asarray(T, float)
    r, phi = pixel_polar(T.shape)
    r_max = min(T.shape) / 2 if r_max is None else r_max
    sel = (np.abs(np.sin(2 * phi)) >= min_sin2phi) & (r < r_max - 1.0)
    rr = r[sel]
    I = T[sel] / np.sin(2 * phi[sel]) ** 2
    edges = np.arange(0.0, r_max + bin_px, bin_px)
    idx = np.digitize(rr, edges) - 1
    nb = len(edges) - 1
    cnt = np.bincount(idx, minlength=nb)[:nb]
    tot = np.bincount(idx, weights=I, minlength=nb)[:nb]
    prof = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    centres = edges[:-1] + bin_px / 2
    good = np.isfinite(prof)
    prof = np.interp(centres, centres[good], prof[good])
    ker = np.array([1, 2, 3, 2, 1], float)
    sm = np.convolve(prof, ker / ker.sum(), mode="same")
    peak = float(np.max(sm))
    cand = [k for k in range(2, nb - 2) if sm[k] <= sm[k - 1] and sm[k] < sm[k + 1]
            and sm[k] < 0.25 * peak and centres[k] > 2.0]
    # merge neighbours closer than 2 px
    mins = []
    for k in cand:
        if mins and centres[k] - centres[mins[-1]] < 2.0:
            if sm[k] < sm[mins[-1]]:
                mins[-1] = k
            continue
        mins.append(k)
    r0 = centres[mins]
    out = []
    for i, rc in enumerate(r0):
        gaps = [abs(rc - r0[j]) for j in (i - 1, i + 1) if 0 <= j < len(r0)]
        gaps.append(rc)  # the first ring: spacing to the centre
        w = window * min(gaps)
        near = np.abs(rr - rc) <= max(w, 1.0)
        if near.sum() < 6:
            continue
        c2, c1, _ = np.polyfit(rr[near] - rc, I[near], 2)
        if c2 <= 0:
            continue
        out.append(rc - c1 / (2 * c2))
    return np.array(out)


# ----------------------------------------------------------------------------- melatopes

def local_minima_subpixel(Y, valid, *, count=2, exclusion_px=8.0, edge_px=1.0, fit_px=2):
    """The ``count`` darkest isolated minima of ``Y`` inside ``valid``, refined to sub-pixel.

    Candidates are pixels that are the minimum of their 3×3 neighbourhood, taken
    darkest first, at least ``exclusion_px`` apart. Each is refined to the
    centroid of ``(level − Y)+`` over the valid pixels within ``fit_px``
    (``level`` halfway from the minimum to the image median).
    Returns (count, 2) image coordinates (x right, y up, pixels from the centre).
    """
    from scipy.ndimage import minimum_filter, binary_erosion

    Y = np.asarray(Y, float)
    H, W = Y.shape
    inner = binary_erosion(valid, iterations=int(edge_px)) if edge_px >= 1 else valid
    big = np.where(valid, Y, np.inf)
    locmin = (big == minimum_filter(big, size=3, mode="nearest")) & inner
    ii, jj = np.nonzero(locmin)
    order = np.argsort(Y[ii, jj])
    picked = []
    for o in order:
        p = (ii[o], jj[o])
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= exclusion_px for q in picked):
            picked.append(p)
        if len(picked) == count:
            break
    out = []
    med = float(np.median(Y[valid]))
    for i, j in picked:
        # centroid of the darkness (level - Y)+ in a window: the dark spot about a conical
        # point of the retardation is symmetric, so its centroid is the point itself
        i0, i1 = max(0, i - fit_px), min(H, i + fit_px + 1)
        j0, j1 = max(0, j - fit_px), min(W, j + fit_px + 1)
        di, dj = np.meshgrid(np.arange(i0, i1) - i, np.arange(j0, j1) - j, indexing="ij")
        m = valid[i0:i1, j0:j1]
        level = Y[i, j] + 0.5 * (med - Y[i, j])
        w = np.where(m, np.clip(level - Y[i0:i1, j0:j1], 0, None), 0.0)
        cx = float(np.sum(w * dj) / np.sum(w)) if np.sum(w) > 0 else 0.0
        cy = float(np.sum(w * -di) / np.sum(w)) if np.sum(w) > 0 else 0.0
        out.append((j + 0.5 - W / 2 + cx, H / 2 - (i + 0.5) + cy))
    return np.array(out)


def mallard_separation(n_alpha, n_beta, n_gamma, na, r_max, *, acute="x"):
    """Expected melatope separation (pixels): D = K sin E, sin E = n_β sin V, K = 2 r_max / NA.

    ``V``: the binormals' half-angle from the acute bisectrix (tan² V_z =
    (n_α⁻² − n_β⁻²)/(n_β⁻² − n_γ⁻²); V_x = 90° − V_z). Returns (D, 2V in degrees, sin E).
    """
    ea, eb, eg = 1 / n_alpha**2, 1 / n_beta**2, 1 / n_gamma**2
    Vz = math.atan2(math.sqrt(ea - eb), math.sqrt(eb - eg))
    V = Vz if acute == "z" else math.pi / 2 - Vz
    sinE = n_beta * math.sin(V)
    if sinE >= 1:
        raise ValueError("the melatopes are outside the objective's view (sin E >= 1)")
    return 2 * r_max * sinE / na, math.degrees(2 * V), sinE


# ----------------------------------------------------------------------------- rotation

def polar_resample(img, *, n_r=None, n_phi=720, r_min_frac=0.05, r_max_frac=0.92):
    """(n_r, n_phi) samples of ``img`` on circles about the image centre (bicubic)."""
    from scipy.ndimage import map_coordinates

    H, W = img.shape
    r_max = min(H, W) / 2
    n_r = n_r or int(r_max)
    rs = np.linspace(r_min_frac * r_max, r_max_frac * r_max, n_r)
    ph = np.arange(n_phi) * 2 * np.pi / n_phi
    x = rs[:, None] * np.cos(ph)[None, :]
    y = rs[:, None] * np.sin(ph)[None, :]
    # image coordinates -> array index (row, col) of pixel centres
    col = x + W / 2 - 0.5
    row = H / 2 - 0.5 - y
    return map_coordinates(np.asarray(img, float), [row, col], order=3, mode="nearest"), rs


def rotation_between(a, b, *, n_phi=1440, r_weight=True, r_max_frac=0.92, symmetry=1):
    """Angle (degrees, counter-clockwise in the image: right towards up) that turns ``a`` into ``b``.

    Both images are resampled on circles about the centre; the azimuthal
    cross-correlation summed over radii (each circle's mean removed, weighted by
    r) peaks at the rotation; a parabola through the peak and its neighbours
    gives the sub-sample angle. ``symmetry``: the figure's rotational order (2
    for a centrosymmetric biaxial figure): the angle is returned modulo 360°/order.
    """
    pa, rs = polar_resample(a, n_phi=n_phi, r_max_frac=r_max_frac)
    pb, _ = polar_resample(b, n_phi=n_phi, r_max_frac=r_max_frac)
    pa = pa - pa.mean(axis=1, keepdims=True)
    pb = pb - pb.mean(axis=1, keepdims=True)
    w = rs[:, None] if r_weight else 1.0
    # corr[k] = sum_phi pa(phi) pb(phi + k): b(phi + k) = a(phi) when b is a turned by k
    corr = np.fft.irfft(np.sum(w * np.conj(np.fft.rfft(pa, axis=1)) * np.fft.rfft(pb, axis=1), axis=0),
                        n=n_phi)
    k = int(np.argmax(corr))
    y0, y1, y2 = corr[(k - 1) % n_phi], corr[k], corr[(k + 1) % n_phi]
    den = y0 - 2 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    ang = (k + frac) * 360.0 / n_phi
    period = 360.0 / symmetry
    return (ang + period / 2) % period - period / 2


def image_turn_sign(right, up, axis):
    """+1 when a world rotation about ``axis`` (right-handed) turns the image counter-clockwise."""
    return float(np.sign(np.dot(np.cross(right, up), axis)))


# ----------------------------------------------------------------------------- conical refraction

def conical_ring_expected(n_alpha, n_beta, n_gamma, principal_axes, binormal, d_mm, *, samples=720):
    """Closed-form ring of internal conical refraction on the exit face of a plate normal to ``binormal``.

    For the wave normal ``s`` along the binormal, every ``D(ψ) ⊥ s`` is an
    eigen-polarization; ``E = η D`` and the ray ``t ∝ E × (s × E)`` (Born & Wolf
    §15.3.4). A ray entering at the origin leaves the face ``d`` below at
    ``d t_⊥ / (t·s)``. Returns a dict: ``centre`` (3,) and ``diameter`` in mm, ``chi`` (radians: the
    largest ray angle from ``s``, the cone's full apex angle, since the binormal
    is one of its generators) and ``roundness`` (spread of the radii / radius).
    """
    A = np.asarray(principal_axes, float)  # rows: alpha, beta, gamma axes
    eta = np.diag(1 / np.array([n_alpha, n_beta, n_gamma]) ** 2)
    eta_w = A.T @ eta @ A
    s = np.asarray(binormal, float)
    s = s / np.linalg.norm(s)
    u = np.cross(s, [1.0, 0, 0]) if abs(s[0]) < 0.9 else np.cross(s, [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(s, u)
    psi = np.linspace(0, np.pi, samples, endpoint=False)
    D = np.cos(psi)[:, None] * u + np.sin(psi)[:, None] * v
    E = D @ eta_w.T
    t = np.cross(E, np.cross(s, E))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    exit_pts = d_mm * (t - (t @ s)[:, None] * s) / (t @ s)[:, None]
    centre = exit_pts.mean(axis=0)
    radius = np.linalg.norm(exit_pts - centre, axis=1)
    return {"centre": centre, "diameter": 2 * float(radius.mean()),
            "chi": float(np.max(np.arccos(np.clip(t @ s, -1, 1)))),
            "roundness": float(np.ptp(radius) / radius.mean())}


def ring_profile(img, centre_xy, *, pixel_mm=1.0, bin_px=0.5):
    """Azimuthally averaged profile about ``centre_xy`` (image coordinates, pixels): (r_mm, mean)."""
    r, _ = _polar_about(img.shape, centre_xy)
    edges = np.arange(0, r.max() + bin_px, bin_px)
    idx = np.digitize(r.ravel(), edges) - 1
    nb = len(edges) - 1
    cnt = np.bincount(idx, minlength=nb)[:nb]
    tot = np.bincount(idx, weights=np.asarray(img, float).ravel(), minlength=nb)[:nb]
    prof = np.where(cnt > 0, tot / np.maximum(cnt, 1), 0.0)
    return (edges[:-1] + bin_px / 2) * pixel_mm, prof


def _polar_about(shape, centre_xy):
    H, W = shape
    x = np.arange(W) + 0.5 - W / 2 - centre_xy[0]
    y = H / 2 - (np.arange(H) + 0.5) - centre_xy[1]
    xx, yy = np.meshgrid(x, y)
    return np.hypot(xx, yy), np.arctan2(yy, xx)


def measure_ring(img, *, pixel_mm=1.0, axis_xy=(0.0, 0.0)):
    """Measure a conical-refraction ring image (screen irradiance, H × W).

    Centre: the intensity-weighted centroid of the bright pixels (above half
    the maximum), refined by maximising the sharpness (peak height) of the
    azimuthal profile over the centre. Then from the profile: the two bright
    rings (the two highest separated maxima), the dark ring (the minimum between
    them). Returns a dict in mm: ``centre``, ``offset`` (centre − pinhole axis
    point ``axis_xy``), ``offset_azimuth_deg``, ``bright_radii``, ``dark_radius``,
    ``diameter`` (2 × dark radius: the geometric ring), ``contrast`` (dark / mean bright).
    """
    from scipy.optimize import minimize

    img = np.asarray(img, float)
    H, W = img.shape
    x = np.arange(W) + 0.5 - W / 2
    y = H / 2 - (np.arange(H) + 0.5)
    xx, yy = np.meshgrid(x, y)
    m = img >= 0.5 * img.max()
    c0 = np.array([np.sum(xx[m] * img[m]), np.sum(yy[m] * img[m])]) / np.sum(img[m])

    def neg_sharp(c):
        _, prof = ring_profile(img, c, bin_px=0.5)
        return -float(np.max(prof))

    c = minimize(neg_sharp, c0, method="Nelder-Mead", options={"xatol": 0.02, "fatol": 1e-9}).x
    r, prof = ring_profile(img, c, pixel_mm=pixel_mm, bin_px=0.5)
    ker = np.array([1, 2, 1], float) / 4
    sm = np.convolve(prof, ker, mode="same")
    peaks = [k for k in range(1, len(sm) - 1) if sm[k] >= sm[k - 1] and sm[k] > sm[k + 1]]
    peaks.sort(key=lambda k: -sm[k])
    if len(peaks) < 2:
        raise ValueError("no double ring found")
    p1 = peaks[0]
    p2 = next(k for k in peaks[1:] if abs(k - p1) >= 3)
    lo, hi = sorted((p1, p2))
    kd = lo + int(np.argmin(sm[lo:hi + 1]))

    def vertex(k):
        if 0 < k < len(sm) - 1:
            y0, y1, y2 = sm[k - 1], sm[k], sm[k + 1]
            den = y0 - 2 * y1 + y2
            if den != 0:
                return r[k] + 0.5 * (y0 - y2) / den * (r[1] - r[0])
        return r[k]

    bright = sorted([vertex(lo), vertex(hi)])
    dark = vertex(kd)
    centre = np.array(c) * pixel_mm
    off = centre - np.asarray(axis_xy, float)
    return {"centre": centre.tolist(), "offset": off.tolist(),
            "offset_azimuth_deg": math.degrees(math.atan2(off[1], off[0])),
            "bright_radii": bright, "dark_radius": dark, "diameter": 2 * dark,
            "contrast": float(sm[kd] / (0.5 * (sm[lo] + sm[hi])))}
