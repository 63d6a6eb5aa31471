r"""The polarized spectral crystal tracer (backward, camera -> light).

Wavefront design: every pass traces ``W * H * spp_pass`` paths; each bounce
is a handful of Dr.Jit kernels over the live lanes. Lanes that hit a crystal
are grouped by the (incident medium, transmitted medium) pair, so each group
calls the local model (:func:`crystalbox.renderer.localmodel.solve`) with
media known statically (isotropic or not): no anisotropic work where both
sides are isotropic.

Backward tracing with a forward local model (derivation in docs/renderer.md):

* **Time reversal.** The backward state at an interface -- the camera-side
  path arriving with wave normal ``k`` (and, in a crystal, mode ``m`` and ray
  direction ``s``) -- is itself a valid forward incident wave (lossless media
  with real symmetric epsilon are time-reversal invariant; a mode reversed is
  the same mode). Solving it forward gives outgoing waves ``j``; the time
  reverse of each is a physical wave that feeds the camera-side wave, with the
  same power coefficient (reciprocity of the power-normalised scattering
  matrix). The path continues along the ray (Poynting) direction of ``j``.
* **Choice of wave.** Among all propagating outgoing waves, ``j`` is chosen
  with probability ``p_j = P_j / sum P`` (``P_j`` its power for unpolarized
  light, or for the incident mode); for lossless media ``sum P = 1`` and the
  weights stay near one.
* **Polarization.** ``M`` (4x4, per lane) maps the Stokes vector of light
  arriving at the current vertex, on the frame ``(e1, k_phys x e1)``, to the
  Stokes vector at the camera (``e1`` = image right). Each event multiplies
  ``M`` on the right by the *reciprocal* transfer ``X / p_j``:

  - isotropic -> isotropic wave with Mueller ``T`` (from the local model, on
    the reversed bases): ``X = Delta T^T Delta``, ``Delta = diag(1, 1, -1, 1)``
    (Sekera's reciprocity relation);
  - isotropic incidence -> mode with power row ``w`` (``P = w . S``): the
    physical mode leaving the crystal towards the camera has Stokes
    ``2 Delta w``: ``X = (2 Delta w) e0^T``;
  - mode -> isotropic wave with Stokes ``s`` (unit incident power): the
    physical light entering the crystal into the mode has power row
    ``(1/2) Delta s``: ``X = e0 ((1/2) Delta s)^T``;
  - mode -> mode with power ``P``: ``X = P e0 e0^T``.

  Inside an anisotropic medium only column 0 of ``M`` is non-zero: the state
  is the mode with a scalar intensity. Emitters are unpolarized: a path
  that reaches one with radiance ``L`` adds ``L M[:, 0]`` to the pixel.
* **Crystals in contact** (twin planes, intergrowths). A face shared by two crystals
  (:func:`crystalbox.renderer.world.find_contacts`, once per scene) is an interface
  between their media: a hit on it, on either of the two coincident triangles, is the
  pair (crystal the path is in, crystal on the other side), solved by the same local
  model with both sides anisotropic (mode incidence; transfer ``X = P e0 e0^T``), so a
  path can cross into the other crystal in either of its modes, or be reflected (total
  internal reflection at the twin plane included). The new origin is nudged off the face
  along the normal by ``max(2e-5 (1 + |x|), 2 tol)`` mm, beyond both triangles (``tol``
  the contact tolerance, 1e-4 mm by default). A scene without contacts has no
  crystal-crystal pairs, so none of this work.
* **Dispersion.** Indices come from the Sellmeier formulas at the path's hero
  wavelength (lane 0); where anything disperses, lanes 1-3 are switched off
  and lane 0 is weighted by 4.
* **Variance reduction** (TraceSettings, docs/renderer.md "Variance reduction"; each
  unbiased): on the fixed set a path carries every wavelength until it first disperses
  (the emission summed by the trapezoid weights); there it splits into ``spectral_split``
  children on stratified wavelengths; at the first ``split_depth`` events every outgoing
  wave is followed (children at weight ``X_j``, Russian roulette below ``split_threshold``);
  pixel positions and wavelength coordinates may come from Owen-scrambled Sobol' points
  (:mod:`crystalbox.renderer.sampling`). Children are new lanes; at most
  :data:`LIVE_BUDGET` are alive per bounce. Light is summed per pixel in float64 in lane
  order, so a pass is deterministic however many lanes share a pixel.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from . import sensors
from . import spectral as sp
from .branching import LIVE_BUDGET, PATH_UNIT, Branching, _gather, _scatter
from .sampling import SAMPLERS, stratified_points
from .world import RenderScene, build_mitsuba

DELTA = (1.0, 1.0, -1.0, 1.0)


@dataclass
class TraceSettings:
    max_depth: int = 15           # crystal interface events per path (the paper's trace depth)
    spectral: sp.SpectralSettings = field(default_factory=sp.SpectralSettings)
    precision: str = "float32"
    polarization: bool = True     # carry Stokes/Mueller; False: scalar (unpolarized powers)
    dispersion: bool | None = None  # None: from the scene
    absorption: bool = True       # False: absorbing media traced as lossless (approximation)
    variant: str = "llvm_ad_spectral_polarized"
    # variance reduction (docs/renderer.md, "Variance reduction")
    all_wavelengths: bool = True  # fixed set: every wavelength on a path until it disperses
    spectral_split: int = 21      # children per path at its first dispersive interface
    split_depth: int = 1          # interface events at which every outgoing wave is followed
    split_threshold: float = 0.25  # split children of probability below this: Russian roulette
    sampler: str = "stratified"   # pixel position and wavelength: independent | stratified

    def __post_init__(self):
        if self.sampler not in SAMPLERS:
            raise UserError(f"expected one of {', '.join(SAMPLERS)}, got {self.sampler!r}",
                            field="render.sampler")
        if not (isinstance(self.spectral_split, int) and self.spectral_split >= 1):
            raise UserError(f"expected a whole number >= 1, got {self.spectral_split!r}",
                            field="render.spectral_split")
        if not (isinstance(self.split_depth, int) and self.split_depth >= 0):
            raise UserError(f"expected a whole number >= 0, got {self.split_depth!r}",
                            field="render.split_depth")
        if not (0.0 <= self.split_threshold < 1.0):
            raise UserError(f"expected a number in [0, 1), got {self.split_threshold!r}",
                            field="render.split_threshold")

    def variance_reduction(self) -> dict:
        return {"all_wavelengths": self.all_wavelengths, "spectral_split": self.spectral_split,
                "split_depth": self.split_depth, "split_threshold": self.split_threshold,
                "sampler": self.sampler}

    def to_dict(self) -> dict:
        return {"max_depth": self.max_depth, "precision": self.precision,
                **self.variance_reduction(),
                "absorption": self.absorption,
                "polarization": self.polarization, "dispersion": self.dispersion,
                "variant": self.variant,
                "spectral": {"mode": self.spectral.mode, "count": self.spectral.count,
                             "lo_nm": self.spectral.lo_nm, "hi_nm": self.spectral.hi_nm,
                             "observer": self.spectral.observer}}


#: output channels in order
CHANNELS = ("R", "G", "B", "S0", "S1", "S2", "S3")


def _sorted_medium(medium, wl_ref=589.3):
    """(permutation, axes rows) so the local model gets ascending indices."""
    n = np.array([float(x) for x in medium.principal_indices(wl_ref)])
    perm = np.argsort(n, kind="stable")
    axes = np.asarray(medium.axes, float)[perm]
    return perm, axes


def _mueller_product(M, X, pol: bool):
    """M X for 4x4 Mueller matrices as lists of rows, skipping the entries of X that are zero (None
    or a literal 0.0); without polarization only the [0][0] entry. An entry with no term is None."""
    out = [[None] * 4 for _ in range(4)]
    n = 4 if pol else 1
    for r in range(n):
        for c in range(n):
            acc = None
            for k in range(n):
                x = X[k][c]
                if x is None or (isinstance(x, float) and x == 0.0):
                    continue
                t = M[r][k] * x
                acc = t if acc is None else acc + t
            out[r][c] = acc
    return out


class Tracer(Branching):
    """Renders a :class:`RenderScene` in passes; :meth:`render_pass` returns per-pixel sums."""

    def __init__(self, rs: RenderScene, settings: TraceSettings):
        from ..jit import mitsuba, precision

        self.rs = rs
        self.settings = settings
        self.mi = mi = mitsuba(settings.variant)
        if not settings.variant.startswith("llvm_ad_spectral") and not settings.variant.startswith("cuda_ad_spectral"):
            raise UserError(f"the crystal tracer needs a spectral variant, got {settings.variant!r}",
                            field="render.variant")
        # the local model's precision: the kernels' own float32, or float64 (the solve runs on
        # Float64 copies of its inputs; its outputs are rounded back to the variant's float32)
        self.P = precision(settings.precision)
        self.scene, info = build_mitsuba(mi, rs)
        self.crystal_of_id = info["crystal_of_id"]
        self._keepalive = info["keepalive"]

        # per registry id: 0 wall/lamp/black, 1..K crystal k, K+1..K+P polarizer p
        K = len(rs.crystals)
        size = max(self.crystal_of_id) + 1
        table = np.zeros(size, np.uint32)
        for sid, c in self.crystal_of_id.items():
            table[sid] = c
        for sid, q in info["polarizer_of_id"].items():
            table[sid] = K + q
        self._crystal_table = mi.UInt32(table)
        self.n_crystals = K
        # crystal-crystal contacts (twin planes): per crystal code, the offset of its
        # triangles in one flat table of neighbour codes (0: the ambient medium)
        self.contacts = info["contacts"]
        self.contact_pairs = [(a, b) for (i, j) in self.contacts.pairs for (a, b) in ((i, j), (j, i))]
        if self.contacts.any:
            offs = np.zeros(K + 1, np.uint32)
            offs[1:] = np.cumsum([0] + [len(x) for x in self.contacts.neighbour[:-1]])
            self._contact_offset = mi.UInt32(offs)
            self._contact_table = mi.UInt32(np.concatenate(self.contacts.neighbour).astype(np.uint32))
        # media: 0 = ambient, i = crystal i interior
        self.media = [rs.ambient] + [c.medium for c in rs.crystals]
        self.sorted_media = [_sorted_medium(m) for m in self.media]
        self.dispersive = rs.dispersive if settings.dispersion is None else bool(settings.dispersion)
        self.spectral = sp.SpectralSampler(mi, settings.spectral)
        # absorption per principal axis (1/mm), resampled on a 1 nm grid 360-830 nm
        self._absorption = {}
        grid = np.arange(360.0, 831.0, 1.0)
        for m, med in enumerate(self.media):
            a = med.material.absorption
            if a is not None and settings.absorption:
                rows = a(grid)  # (3, K): crystal-frame axes x, y, z
                self._absorption[m] = [mi.Float(r.astype(np.float32)) for r in rows]
        if 0 in self._absorption:
            raise UserError("an absorbing ambient medium is not supported (the walls emit into "
                            "a lossless box)", field="box.medium")
        #: in units of PATH_UNIT per camera path (render.py divides)
        self.stats = {"lost_paths": 0, "truncated_paths": 0}
        self.path_unit = PATH_UNIT
        # variance reduction: the fixed set carried whole until a path disperses (absorbing
        # media are traced on the 4 lanes, whose throughputs carry the absorption)
        ss = settings.spectral
        self.full_set = bool(settings.all_wavelengths and ss.mode == "fixed" and not self._absorption)
        if self.full_set:
            lo, step, table = sp.response_table(ss)
            grid = lo + step * np.arange(table.shape[1])
            lam = ss.fixed_wavelengths()
            c = ss.fixed_weights()
            ybar = sp.cie1931_table(grid)[1]
            rows = [np.interp(lam, grid, table[ch]) * c for ch in range(3)] + [np.interp(lam, grid, ybar) * c]
            self._fixed_groups = []
            for g in range(0, len(lam), sp.LANES):
                wl_g = [float(x) for x in lam[g:g + sp.LANES]]
                w_g = [[float(x) for x in r[g:g + sp.LANES]] for r in rows]
                pad = sp.LANES - len(wl_g)
                self._fixed_groups.append((wl_g + [wl_g[-1]] * pad, [w + [0.0] * pad for w in w_g]))
        # the fixed set's light per texel (branching.Branching._emission_table)
        self._emission = self._emission_table() if self.full_set else None
        # where a path picks its wavelength(s): an interface with a dispersive medium (every
        # crystal interface when dispersion is forced on, none when it is off)
        forced = settings.dispersion is True
        self._disp_medium = [bool(self.dispersive and (forced or med.material.dispersive))
                             for med in self.media]
        #: live paths at any bounce: a split that would exceed it samples instead
        self.live_budget = LIVE_BUDGET
        self._splits = settings.spectral_split > 1 or settings.split_depth > 0

    # ------------------------------------------------------------------ media on lanes
    def _medium_arrays(self, m: int, lam):
        """localmodel.MediumArrays of medium ``m`` at hero wavelength ``lam`` (Float per lane)."""
        from . import localmodel as itf

        med = self.media[m]
        perm, axes = self.sorted_media[m]
        mat = med.material
        if self.dispersive and mat.dispersive:
            lam = self.P.Float(lam) if self.P.name == "float64" else lam
            vals = [f.dr(lam, self.P.Float) for f in mat.indices]
            if mat.kind == "isotropic":
                n3 = [vals[0]] * 3
            elif mat.kind == "uniaxial":
                n3 = [vals[0], vals[0], vals[1]]
            else:
                n3 = list(vals)
            n = [n3[i] for i in perm]
        else:
            # constant indices, or dispersion switched off: the indices at 589.3 nm
            n3 = [float(x) for x in med.principal_indices(589.3)]
            n = [n3[i] for i in perm]
        ax = tuple(tuple(float(x) for x in axes[i]) for i in range(3))
        return itf.medium(self.P, n, ax, isotropic=(mat.kind == "isotropic"),
                          uniaxial=(mat.kind == "uniaxial"))

    # ------------------------------------------------------------------ one pass
    def render_pass(self, pass_index: int, spp: int, seed: int = 0, sample_offset: int | None = None):
        """Trace ``spp`` samples per pixel; returns a (H, W, 7) float64 array of sums.

        Each bounce: intersect the live paths, add the light of those that reached an
        emitter, keep (compact) those that hit a crystal, and let the local model
        handle their interface event. Paths are independent of the pass size: the random
        numbers depend on (seed, pass index, lane) only.
        """
        import drjit as dr

        mi = self.mi
        cam = self.rs.camera
        W, H = cam.width, cam.height
        n = W * H * spp
        if n >= 2**31:
            raise UserError("too many samples in one pass", field="render.pass_spp")
        idx = dr.arange(mi.UInt32, n)
        init = (int(seed) * 0x9E3779B1 + int(pass_index) * 0x85EBCA77 + 0x2545F491) & 0xFFFFFFFFFFFF
        rng = mi.PCG32(n, init, idx)
        pix = idx // spp
        stratified = self.settings.sampler == "stratified"
        if stratified:
            pts = stratified_points(seed, pass_index, W * H, spp)
            px = mi.Float(pix % W) + mi.Float(pts[0])
            py = mi.Float(pix // W) + mi.Float(pts[1])
        else:
            px = mi.Float(pix % W) + rng.next_float32()
            py = mi.Float(pix // W) + rng.next_float32()
        u_lens = mi.Point2f(rng.next_float32(), rng.next_float32())
        o, d, valid, e1 = sensors.generate(mi, cam, px, py, u_lens)
        # every state array must have one entry per lane (scatters below write into them)
        o, d, e1 = o + dr.zeros(mi.Point3f, n), d + dr.zeros(mi.Vector3f, n), e1 + dr.zeros(mi.Vector3f, n)
        valid = valid & dr.full(mi.Bool, True, n)
        if stratified:
            u_wl = mi.Float(pts[2])
        else:
            # wavelengths: the golden-ratio sequence of the pixel's sample index, rotated per lane
            if sample_offset is None:
                sample_offset = pass_index * spp
            # golden-ratio Weyl sequence in exact 32-bit integer arithmetic (a float product
            # would lose the fraction at large sample indices), rotated by a uniform draw from
            # the lane's own stream (seeded by seed, pass and lane): every u is uniform and
            # independent across seeds (a PCG32 with the pixel as its sequence, meant as one
            # rotation per pixel, correlates renders at different seeds)
            s_index = mi.UInt32(idx % spp) + mi.UInt32(sample_offset & 0xFFFFFFFF)
            weyl = s_index * 0x9E3779B9  # wraps mod 2^32
            u_wl = mi.Float(weyl >> 8) * (1.0 / (1 << 24)) + rng.next_float32()
            u_wl = dr.select(u_wl >= 1.0, u_wl - 1.0, u_wl)
        wl, wlw = self.spectral.sample(u_wl)
        wlw = wlw + dr.zeros(mi.UnpolarizedSpectrum, n)
        # per pixel and channel, summed in float64 in lane order (np.bincount): deterministic
        # however many paths (split children) of one pixel add light in the same bounce
        film = np.zeros((len(CHANNELS), W * H))
        # camera rays carry a minimal state; the rest is created for the paths that hit a
        # crystal (the Mueller matrix starts as the identity on the camera's basis)
        st = {"o": o, "d": d, "e1": e1, "lane": idx, "rng": rng, "wl": wl, "wlw": wlw}
        if self.full_set:
            st["u_wl"] = u_wl + dr.zeros(mi.Float, n)
        dr.eval(o, d, e1, wl, wlw, rng.state, rng.inc, valid, st.get("u_wl"))
        t0 = time.perf_counter()
        depth = 0
        active = valid
        while True:
            ray = mi.Ray3f(st["o"], st["d"], 0.0, st["wl"])
            # trace once (materialised), derive the surface interaction lazily from it: the
            # fields are used by several kernels, which would otherwise each re-trace
            pi = self.scene.ray_intersect_preliminary(ray, True, active)
            dr.eval(pi)
            si = pi.compute_surface_interaction(ray, mi.RayFlags.All, active)
            ok = active & si.is_valid()
            sid = dr.reinterpret_array(mi.UInt32, si.shape)
            crystal = dr.gather(mi.UInt32, self._crystal_table, sid, ok)
            hit = ok & (crystal > 0)  # a crystal face or a polarizer sheet
            in_air = (st["med"] == 0) if "med" in st else True
            em_mask = ok & (crystal == 0) & in_air
            if "alpha" in st:  # Beer-Lambert along the segment just traced (0 in the ambient)
                t_seg = dr.select(ok, pi.t, 0.0)
                st["tp"] = st["tp"] * dr.exp(-st["alpha"] * t_seg)
            self._splat(film, st, pi, ray, em_mask, spp)
            if "med" in st:
                self.stats["lost_paths"] += self._paths_in(st, ok & (crystal == 0) & ~in_air)
            if depth >= self.settings.max_depth:
                self.stats["truncated_paths"] += self._paths_in(st, hit)
                break
            live = dr.compress(hit)
            if dr.width(live) == 0:
                break
            st["_crystal"] = crystal
            if self.contact_pairs:
                # the crystal on the other side of the face hit (0: the ambient medium)
                on_c = hit & (crystal <= self.n_crystals)
                base = dr.gather(mi.UInt32, self._contact_offset, crystal, on_c)
                st["_other"] = dr.gather(mi.UInt32, self._contact_table, base + si.prim_index, on_c)
            st = self._compact(st, live)
            # the surface interaction of the compacted paths only, from their preliminary hit
            pic = dr.gather(mi.PreliminaryIntersection3f, pi, live)
            sic = pic.compute_surface_interaction(mi.Ray3f(st["o"], st["d"], 0.0, st["wl"]),
                                                  mi.RayFlags.All)
            st["_p"], st["_n"] = sic.p, sic.n
            if "M" not in st:
                m = dr.width(live)
                st["M"] = [[dr.full(mi.Float, 1.0 if i == j else 0.0, m) for j in range(4)]
                           for i in range(4)]
                st["med"] = dr.zeros(mi.UInt32, m)
                st["mode"] = dr.full(mi.Int32, 1, m)
                st["wn"] = mi.Vector3f(st["d"])
                st["tp"] = dr.full(mi.UnpolarizedSpectrum, 1.0, m)
                st["hero"] = dr.full(mi.Bool, False, m)
                if self._absorption:
                    st["alpha"] = dr.zeros(mi.UnpolarizedSpectrum, m)
            st["active"] = dr.full(mi.Bool, True, dr.width(live))
            st = self._interfaces(st, depth)
            for k in ("_p", "_n", "_crystal", "_other", "_branch"):
                st.pop(k, None)
            self._eval(st)
            active = st["active"]
            depth += 1
        dr.sync_thread()
        self.last_trace_s = time.perf_counter() - t0
        out = np.ascontiguousarray(film.reshape(len(CHANNELS), H, W).transpose(1, 2, 0))
        colour = sp.to_output_colour(self.settings.spectral, out[..., :3])
        out[..., :3] = colour
        return out

    def _compact(self, st, ids):
        """The state restricted to lanes ``ids`` (every per-lane array gathered)."""
        import drjit as dr

        mi = self.mi
        out = {}
        for k, v in st.items():
            if k == "rng":
                r = mi.PCG32(v)
                r.state = dr.gather(type(v.state), v.state, ids)
                r.inc = dr.gather(type(v.inc), v.inc, ids)
                out[k] = r
            elif k == "M":
                out[k] = [[dr.gather(mi.Float, x, ids) for x in row] for row in v]
            else:
                out[k] = _gather(type(v), v, ids)
        dr.eval(*[out[k] for k in out if k != "rng"], out["rng"].state, out["rng"].inc)
        return out

    def _eval(self, st):
        import drjit as dr

        dr.eval(st["o"], st["d"], st["e1"], st["wn"], st["M"], st["med"], st["mode"],
                st["active"], st["rng"].state, st["rng"].inc, st["tp"], st["wl"], st["wlw"],
                st["hero"], st["lane"], st.get("u_wl"), st.get("share"))
        if "alpha" in st:
            dr.eval(st["alpha"])

    # ------------------------------------------------------------------ interfaces
    def _interfaces(self, st, depth: int = 0):
        """Handle every (compacted) lane: each hit a crystal face (grouped by the media
        pair) or a polarizer sheet. Returns the state, which splitting may have enlarged."""
        import drjit as dr

        mi = self.mi
        K = self.n_crystals
        if depth < self.settings.split_depth:
            # the ray tree: every lane on a crystal face becomes one child per outgoing wave
            # (the candidates of its media pair; children past that number end at once)
            on_c = np.asarray(st["_crystal"] <= K) & np.asarray(st["active"])
            cands = 4 if self.contact_pairs else 3
            counts = np.where(on_c, cands, 1)
            if counts.sum() <= self.live_budget:
                st, st["_branch"] = self._replicate(st, counts)
                if not on_c.all():  # lanes not split (polarizer sheets) keep branch 0 free
                    st["_branch"] = dr.select(dr.gather(mi.Bool, mi.Bool(on_c), mi.UInt32(
                        np.repeat(np.arange(on_c.size, dtype=np.uint32), counts))),
                        st["_branch"], mi.UInt32(0xFFFFFFFF))
        # then the wavelengths, with the children that fit the rest of the budget
        st = self._wavelength_events(st)
        n_geo, code = st["_n"], st["_crystal"]  # outward normal (counter-clockwise faces)
        for j in range(len(self.rs.polarizers)):
            ids = dr.compress(code == K + 1 + j)
            if dr.width(ids) > 0:
                self._polarizer_event(st, ids, j)
        on_crystal = code <= K
        crystal = dr.select(on_crystal, code, 0)
        entering = dr.dot(st["d"], n_geo) < 0
        # the other side of the face: the ambient medium (0), or the crystal in contact
        # (a twin plane; either of the two coincident faces may be the one hit, and the
        # rule is symmetric: entering B from A through B's face = leaving A through A's)
        other = st["_other"] if "_other" in st else mi.UInt32(0)
        inc_med = dr.select(entering, other, crystal)
        out_med = dr.select(entering, crystal, other)
        mismatch = on_crystal & (inc_med != st["med"])
        # a lane whose medium bookkeeping disagrees with the geometry (numerical leak)
        # cannot continue in an anisotropic medium without its mode: drop it, and count it
        if K > 0:
            self.stats["lost_paths"] += self._paths_in(st, mismatch & st["active"])
        st["active"] = st["active"] & ~mismatch
        N = dr.select(entering, n_geo, -n_geo)  # into the incident medium
        p = st["_p"]
        pairs = [(0, c) for c in range(1, K + 1)] + [(c, 0) for c in range(1, K + 1)]
        pairs += self.contact_pairs  # crystal -> crystal (empty without contacts)
        for (a, b) in pairs:
            mask = on_crystal & ~mismatch & (inc_med == a) & (out_med == b) & st["active"]
            ids = dr.compress(mask)
            if dr.width(ids) == 0:
                continue
            self._event(st, ids, a, b, N, p)
        return st

    def _mode_absorption(self, m, wave, slot, wl):
        """Absorption coefficient (1/mm, per wavelength lane) of a wave in medium ``m``.

        Weak-absorption limit: ``alpha = sum_i alpha_i |e . a_i|^2`` with ``e`` the unit
        electric field of the mode and ``a_i`` the principal axes (dichroism/pleochroism);
        an isotropic wave uses ``alpha_1``.
        """
        import drjit as dr

        mi = self.mi
        rows = self._absorption.get(m)
        if rows is None:
            return mi.UnpolarizedSpectrum(0.0)
        if slot is None or self.media[m].kind == "isotropic":
            wts = (1.0, 0.0, 0.0)
        else:
            axes = np.asarray(self.media[m].axes, float)
            E = wave.E
            norm = sum(E[i].re * E[i].re + E[i].im * E[i].im for i in range(3))
            wts = []
            for ax in axes:
                re = sum(E[i].re * float(ax[i]) for i in range(3))
                im = sum(E[i].im * float(ax[i]) for i in range(3))
                wts.append(mi.Float((re * re + im * im) / norm))
        out = mi.UnpolarizedSpectrum(0.0)
        for k in range(sp.LANES):
            x = dr.clip(wl[k] - 360.0, 0.0, 469.999)
            i = mi.UInt32(x)
            f = x - mi.Float(i)
            acc = mi.Float(0.0)
            for w, row in zip(wts, rows):
                if isinstance(w, float) and w == 0.0:
                    continue
                val = dr.lerp(dr.gather(mi.Float, row, i), dr.gather(mi.Float, row, i + 1), f)
                acc = acc + w * val
            out[k] = acc
        return out

    def _polarizer_event(self, st, ids, j):
        """A thin ideal linear polarizer: ``M <- M P`` and the path goes straight on.

        P is the Mueller matrix of a linear polarizer (principal transmittances 1 and
        ``x``, the extinction) whose axis makes the angle psi with e1 on the physical frame
        ``(e1, k x e1)`` of the light (k = -d), psi from the axis projected normal to k
        (Collett, *Field Guide to Polarization*, linear diattenuator). A polarizer is its own
        reciprocal, so the physical matrix is used as it is.
        """
        import drjit as dr

        mi = self.mi
        q = self.rs.polarizers[j]
        d = _gather(mi.Vector3f, st["d"], ids)
        e1 = _gather(mi.Vector3f, st["e1"], ids)
        pos = _gather(mi.Point3f, st["_p"], ids)
        med = dr.gather(mi.UInt32, st["med"], ids)
        M = [[dr.gather(mi.Float, st["M"][r][c], ids) for c in range(4)] for r in range(4)]
        k = -d
        e2 = dr.cross(k, e1)
        a = mi.Vector3f(*[float(x) for x in np.asarray(q.axis, float) / np.linalg.norm(q.axis)])
        at = a - dr.dot(a, k) * k
        psi = dr.atan2(dr.dot(at, e2), dr.dot(at, e1))
        c2, s2 = dr.cos(2 * psi), dr.sin(2 * psi)
        # the field component along the projected axis passes (transmittance 1), the
        # crossed one with the extinction (an ideal sheet polarizer, any incidence)
        t1 = 1.0
        t2 = float(q.extinction)
        tp, tm, g = 0.5 * (t1 + t2), 0.5 * (t1 - t2), math.sqrt(t1 * t2)
        X = [[mi.Float(tp), tm * c2, tm * s2, 0.0],
             [tm * c2, tp * c2 * c2 + g * s2 * s2, (tp - g) * c2 * s2, 0.0],
             [tm * s2, (tp - g) * c2 * s2, tp * s2 * s2 + g * c2 * c2, 0.0],
             [0.0, 0.0, 0.0, mi.Float(g)]]
        pol = self.settings.polarization
        MX = _mueller_product(M, X, pol)
        for r in range(4 if pol else 1):
            for c in range(4 if pol else 1):
                dr.scatter(st["M"][r][c], MX[r][c] if MX[r][c] is not None else mi.Float(0.0), ids)
        eps = 2e-5 * (1.0 + dr.max(dr.abs(pos)))
        _scatter(st["o"], pos + d * eps, ids)
        # a polarizer sits in the ambient medium; one met inside a crystal is a scene error
        dr.scatter(st["active"], med == 0, ids)

    def _event(self, st, ids, a, b, N_all, p_all):
        """One media pair: solve, choose an outgoing wave, update the lanes ``ids``."""
        import drjit as dr

        from . import localmodel as itf

        mi, P = self.mi, self.P
        n_ids = dr.width(ids)
        # one pair holding every lane (the common case: every lane of the first event enters
        # the crystal, most of the next leave it): the lanes are the state itself, so the
        # gathers and scatters by an identity index are skipped (same values, less traffic)
        full = n_ids == dr.width(st["active"])
        if full:
            g = lambda T, x: x  # noqa: E731
        else:
            g = lambda T, x: _gather(T, x, ids)  # noqa: E731
        d = g(mi.Vector3f, st["d"])
        wn = g(mi.Vector3f, st["wn"])
        e1 = g(mi.Vector3f, st["e1"])
        N = g(mi.Vector3f, N_all)
        pos = g(mi.Point3f, p_all)
        mode = g(mi.Int32, st["mode"])
        M = [[g(mi.Float, st["M"][i][j]) for j in range(4)] for i in range(4)]
        wl = g(mi.UnpolarizedSpectrum, st["wl"])
        rng = mi.PCG32(st["rng"])
        if not full:
            rng.state = dr.gather(type(st["rng"].state), st["rng"].state, ids)
            rng.inc = dr.gather(type(st["rng"].inc), st["rng"].inc, ids)
        lam = wl[0]
        A = self._medium_arrays(a, lam)
        B = self._medium_arrays(b, lam)
        iso_a = A.isotropic is True
        iso_b = B.isotropic is True
        if P.name == "float64":
            F64 = P.Float
            tup = lambda v: (F64(v.x), F64(v.y), F64(v.z))  # noqa: E731
        else:
            tup = lambda v: (v.x, v.y, v.z)  # noqa: E731
        f32 = mi.Float if P.name == "float64" else (lambda x: x)
        v3 = lambda c: mi.Vector3f(f32(c[0]), f32(c[1]), f32(c[2]))  # noqa: E731
        if iso_a:
            k_in = d  # in an isotropic medium the wave normal is the ray direction
            sol = itf.solve(P, A, B, tup(N), tup(k_in), e1=tup(e1))
        else:
            k_in = wn
            sol = itf.solve(P, A, B, tup(N), tup(k_in), mode=mode)

        # candidates: (side, slot or None for an isotropic wave)
        cands = []
        for side, iso_side in (("reflected", iso_a), ("transmitted", iso_b)):
            if iso_side:
                cands.append((side, None))
            else:
                cands.extend([(side, "fast"), (side, "slow")])
        powers, X = [], []
        dl = DELTA
        for side, slot in cands:
            if slot is None:
                wave = sol.wave(side, "fast")
                if iso_a:
                    T = itf.iso_mueller(sol, side)
                    Pu = T[0][0]
                    Xj = [[dl[r] * dl[c] * T[c][r] for c in range(4)] for r in range(4)]
                else:
                    s = itf.mode_stokes_out(sol, side)
                    Pu = s[0]
                    Xj = [[0.5 * dl[c] * s[c] if r == 0 else None for c in range(4)] for r in range(4)]
                prop = sol.wave(side, "fast").propagating | sol.wave(side, "slow").propagating
            else:
                wave = sol.wave(side, slot)
                prop = wave.propagating
                if iso_a:
                    w = itf.power_row(sol, wave)
                    Pu = w[0]
                    Xj = [[2.0 * dl[r] * w[r] if c == 0 else None for c in range(4)] for r in range(4)]
                else:
                    Pu = itf.power(sol, wave)
                    Xj = [[Pu if (r == 0 and c == 0) else None for c in range(4)] for r in range(4)]
            Pu = dr.select(prop, dr.maximum(Pu, 0.0), 0.0)
            powers.append(mi.Float(Pu))
            X.append([[None if x is None else f32(x) for x in row] for row in Xj])
        total = powers[0]
        for q in powers[1:]:
            total = total + q
        u = rng.next_float32()
        alive = total > 1e-12
        if "_branch" in st:
            # a child of the ray tree follows its own wave at weight 1 (X_j itself); one whose
            # wave carries less than ``split_threshold`` of the power goes on with
            # probability p_j / threshold at weight threshold / p_j (Russian roulette)
            chosen = dr.gather(mi.UInt32, st["_branch"], ids)
            Pc = mi.Float(0.0)
            for j, q in enumerate(powers):
                Pc = dr.select(chosen == j, q, Pc)
            alive &= (chosen < len(cands)) & (Pc > 0)
            thr = self.settings.split_threshold
            if thr > 0:
                q_rr = dr.minimum(Pc / (thr * dr.select(alive, total, 1.0)), 1.0)
                alive &= u < q_rr
                w_branch = dr.select(alive, 1.0 / dr.select(alive, q_rr, 1.0), 0.0)
            else:
                w_branch = mi.Float(1.0)
        else:
            u = u * total
            chosen = mi.UInt32(len(cands) - 1)
            acc = mi.Float(0.0)
            found = mi.Bool(False)
            for j, q in enumerate(powers):
                acc = acc + q
                take = ~found & (u < acc)
                chosen = dr.select(take, j, chosen)
                found |= take
            w_branch = None
        # weight 1/p_j = total / P_j folded into X_j
        newM = [[mi.Float(0.0) for _ in range(4)] for _ in range(4)]
        new_dir = mi.Vector3f(d)
        new_wn = mi.Vector3f(wn)
        new_e1 = mi.Vector3f(e1)
        new_mode = mi.Int32(mode)
        new_med = mi.UInt32(a)
        side_sign = mi.Float(1.0)
        new_alpha = dr.zeros(mi.UnpolarizedSpectrum, dr.width(ids)) if "alpha" in st else None
        pol = self.settings.polarization
        for j, (side, slot) in enumerate(cands):
            sel = chosen == j
            if w_branch is None:
                inv = dr.select(powers[j] > 0, total / dr.select(powers[j] > 0, powers[j], 1.0), 0.0)
            else:
                inv = w_branch
            MX = _mueller_product(M, X[j], pol)
            for r in range(4):
                for c in range(4):
                    if MX[r][c] is not None:
                        newM[r][c] = dr.select(sel, MX[r][c] * inv, newM[r][c])
            wave = sol.wave(side, slot or "fast")
            wdir = v3(wave.ray) if slot is not None else v3(wave.wave_normal)
            new_dir = dr.select(sel, wdir, new_dir)
            new_wn = dr.select(sel, v3(wave.wave_normal), new_wn)
            if slot is None:
                new_e1 = dr.select(sel, v3(sol.s_direction), new_e1)
            else:
                # the sheet the wave lies on (differs from the slot where a line crosses one
                # sheet four times: the local model's 'flipped' waves)
                sheet = wave.sheet if isinstance(wave.sheet, int) else mi.Int32(wave.sheet)
                new_mode = dr.select(sel, sheet, new_mode)
            new_med = dr.select(sel, a if side == "reflected" else b, new_med)
            side_sign = dr.select(sel, 1.0 if side == "reflected" else -1.0, side_sign)
            if "alpha" in st:
                alpha_j = self._mode_absorption(a if side == "reflected" else b, wave, slot, wl)
                new_alpha = dr.select(sel, alpha_j, new_alpha)
        new_dir = dr.normalize(new_dir)
        eps = 2e-5 * (1.0 + dr.max(dr.abs(pos)))
        if a > 0 and b > 0:
            # a twin plane: off both coincident faces, which may differ by the tolerance
            eps = dr.maximum(eps, 2.0 * self.contacts.tolerance_mm)
        new_o = pos + N * (side_sign * eps)
        new_wn, new_e1 = dr.normalize(new_wn), dr.normalize(new_e1)
        if full:
            # the new state replaces the old one (every entry one per lane: a literal that no
            # candidate selected is broadcast)
            wide = lambda v: v if dr.width(v) == n_ids else v + dr.zeros(type(v), n_ids)  # noqa: E731
            st["o"], st["d"], st["wn"], st["e1"] = wide(new_o), wide(new_dir), wide(new_wn), wide(new_e1)
            st["mode"], st["med"], st["active"] = wide(new_mode), wide(new_med), wide(alive)
            st["M"] = [[wide(newM[r][c]) for c in range(4)] for r in range(4)]
            if new_alpha is not None:
                st["alpha"] = wide(new_alpha)
            st["rng"].state, st["rng"].inc = rng.state, rng.inc
            return
        # scatter back
        s = lambda arr, v: _scatter(arr, v, ids)  # noqa: E731
        s(st["o"], new_o)
        s(st["d"], new_dir)
        s(st["wn"], new_wn)
        s(st["e1"], new_e1)
        s(st["mode"], new_mode)
        s(st["med"], new_med)
        for r in range(4):
            for c in range(4):
                s(st["M"][r][c], newM[r][c])
        dr.scatter(st["active"], alive, ids)
        if new_alpha is not None:
            _scatter(st["alpha"], new_alpha, ids)
        dr.scatter(st["rng"].state, rng.state, ids)
        dr.scatter(st["rng"].inc, rng.inc, ids)
