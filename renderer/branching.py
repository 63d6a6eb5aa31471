"""The tracer's branching: split children, their path shares, and the light of a bounce.

A mixin of :class:`crystalbox.renderer.tracer.Tracer` (docs/renderer.md, "Variance
reduction"): the spectral split at a path's first dispersive interface, the replication of
lanes into children, the camera-path shares of the path counts, and the splat that adds the
light of the lanes that reached an emitter to their pixels (the whole fixed set or the
path's wavelength lanes).
"""
from __future__ import annotations

import numpy as np

from . import spectral as sp

#: the most paths alive in one bounce of a pass when splitting (memory bound, as a pass's 2^20)
LIVE_BUDGET = 1 << 20

#: a camera path's share in the path counts (lost, truncated): lcm(1..21), so the shares of
#: its children (1/S of a spectral split up to 21, 1/3 or 1/4 of a ray-tree split) are whole
PATH_UNIT = 232792560


def _gather(T, x, ids):
    """Gather lanes ``ids`` of a flat or nested (vector, spectrum) Dr.Jit array."""
    import drjit as dr

    if dr.depth_v(x) == 1:
        return dr.gather(T, x, ids)
    return T(*[_gather(type(x[i]), x[i], ids) for i in range(len(x))])


def _scatter(target, value, ids):
    """Scatter ``value`` into lanes ``ids`` of ``target`` (flat or nested), in place."""
    import drjit as dr

    if dr.depth_v(target) == 1:
        dr.scatter(target, value, ids)
        return
    for i in range(len(target)):
        _scatter(target[i], value[i], ids)


class Branching:
    """Methods of the Tracer that create children and add light (see the module doc)."""

    def _emission_table(self):
        """The light of the whole fixed set per texel of every emitter: the trapezoid sums
        ``sum_k L(lambda_k) w_c(lambda_k)`` (linear sRGB and ybar), evaluated once by the
        emitters themselves at each texel's centre in the splat's own order of operations.

        Emitting textures are sampled nearest-neighbour (world.build_mitsuba), so an emitter's
        radiance is constant on each texel's cell of ``(u, v)`` and a lane's light is the
        entry of its cell: one lookup of four numbers instead of an emitter evaluation per
        group of four wavelengths. Returns (table rows (4 Float), per registry id: offset,
        width, height (UInt32)), or None where an emitter is not a surface of the scene."""
        import drjit as dr

        mi = self.mi
        size = max(self.crystal_of_id) + 1
        offs, wid, hei = (np.zeros(size, np.uint32) for _ in range(3))
        rows = [[] for _ in range(4)]
        n_tab = 0
        for shape in self.scene.shapes():
            em = shape.emitter()
            if em is None:
                continue
            if not shape.id().startswith("surface_"):
                return None
            surf = self.rs.surfaces[int(shape.id().split("_")[1])]
            H, W = surf.texture.shape[:2] if surf.texture is not None else (1, 1)
            sid = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])
            offs[sid], wid[sid], hei[sid] = n_tab, W, H
            r, c = np.divmod(np.arange(W * H), W)
            si = dr.zeros(mi.SurfaceInteraction3f, W * H)
            si.uv = mi.Point2f(mi.Float(((c + 0.5) / W).astype(np.float32)),
                               mi.Float(((r + 0.5) / H).astype(np.float32)))
            si.wi = mi.Vector3f(0.0, 0.0, 1.0)  # the emitting side
            fc = [mi.Float(0.0)] * 3
            fy = mi.Float(0.0)
            for wl_g, w_g in self._fixed_groups:
                si.wavelengths = mi.UnpolarizedSpectrum(*wl_g)
                Le = mi.unpolarized_spectrum(em.eval(si))
                for k in range(sp.LANES):
                    if w_g[3][k] == 0.0:
                        continue
                    fc = [fc[ch] + Le[k] * w_g[ch][k] for ch in range(3)]
                    fy = fy + Le[k] * w_g[3][k]
            for ch, v in enumerate(fc + [fy]):
                rows[ch].append(np.asarray(v + dr.zeros(mi.Float, W * H), np.float32))
            n_tab += W * H
        if n_tab == 0:
            return None
        table = [mi.Float(np.concatenate(r)) for r in rows]
        return table, mi.UInt32(offs), mi.UInt32(wid), mi.UInt32(hei)

    def _tabulated_light(self, si):
        """The whole fixed set's (R, G, B, ybar) sums of the emitter lanes ``si`` hit, from
        :meth:`_emission_table` (zero on an emitter's back, as the area emitter itself, and on
        shapes without one)."""
        import drjit as dr

        mi = self.mi
        table, offs, wid, hei = self._emission
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        W, H = dr.gather(mi.UInt32, wid, sid), dr.gather(mi.UInt32, hei, sid)
        i = dr.minimum(mi.UInt32(dr.maximum(dr.floor(si.uv.x * mi.Float(W)), 0.0)), W - 1)
        j = dr.minimum(mi.UInt32(dr.maximum(dr.floor(si.uv.y * mi.Float(H)), 0.0)), H - 1)
        idx = dr.gather(mi.UInt32, offs, sid) + j * W + i
        # a shape without an emitter (a black wall) has width 0: no light
        lit = (W > 0) & (mi.Frame3f.cos_theta(si.wi) > 0.0)
        return [dr.select(lit, dr.gather(mi.Float, t, idx, lit), 0.0) for t in table]

    def _splat(self, film, st, pi, ray, mask, spp):
        """Add the light of the lanes ``mask`` (they reached an emitting wall from the ambient
        medium) to their pixels in ``film`` ((7, W*H) float64). The work runs on those lanes
        alone (compacted), and each formula only where a lane needs it."""
        import drjit as dr

        mi = self.mi
        ids = dr.compress(mask)
        if dr.width(ids) == 0:
            return
        g = lambda T, x: _gather(T, x, ids)  # noqa: E731
        lam, wlw = g(mi.UnpolarizedSpectrum, st["wl"]), g(mi.UnpolarizedSpectrum, st["wlw"])
        si = dr.gather(mi.PreliminaryIntersection3f, pi, ids).compute_surface_interaction(
            mi.Ray3f(g(mi.Point3f, ray.o), g(mi.Vector3f, ray.d), 0.0, lam), mi.RayFlags.All)
        tp = g(mi.UnpolarizedSpectrum, st["tp"]) if "tp" in st else None
        hero = dr.gather(mi.Bool, st["hero"], ids) if "hero" in st else None
        some_hero = hero is not None and bool(dr.any(hero))
        all_hero = hero is not None and bool(dr.all(hero))

        def emitted(wl):
            si.wavelengths = wl
            return mi.unpolarized_spectrum(si.emitter(self.scene).eval(si))

        col = [mi.Float(0.0)] * 3
        yb = mi.Float(0.0)
        if not self.full_set or some_hero:
            Le = emitted(lam)
            for k in range(sp.LANES):
                f = Le[k] * wlw[k] * (1.0 / sp.LANES)
                if tp is not None:
                    f = f * tp[k]
                r = self.spectral.response(lam[k])
                col = [col[c] + r[c] * f for c in range(3)]
                yb = yb + self.spectral.ybar(lam[k]) * f
        if self.full_set and not all_hero and self._emission is not None:
            # every wavelength of the fixed set, deterministically: the trapezoid rule itself
            *fc, fy = self._tabulated_light(si)
        elif self.full_set and not all_hero:
            fc = [mi.Float(0.0)] * 3
            fy = mi.Float(0.0)
            for wl_g, w_g in self._fixed_groups:
                Le = emitted(mi.UnpolarizedSpectrum(*wl_g))
                for k in range(sp.LANES):
                    if w_g[3][k] == 0.0:
                        continue
                    fc = [fc[c] + Le[k] * w_g[c][k] for c in range(3)]
                    fy = fy + Le[k] * w_g[3][k]
        if self.full_set and not all_hero:
            if not some_hero:
                col, yb = fc, fy
            else:
                col = [dr.select(hero, col[c], fc[c]) for c in range(3)]
                yb = dr.select(hero, yb, fy)
        if "M" in st:
            M0 = [dr.gather(mi.Float, st["M"][i][0], ids) for i in range(4)]
            vals = [col[c] * M0[0] for c in range(3)] + [yb * M0[i] for i in range(4)]
        else:  # straight from the camera: unpolarized
            vals = col + [yb, None, None, None]
        pix = dr.gather(mi.UInt32, st["lane"], ids) // spp
        got = {ch: v for ch, v in enumerate(vals) if v is not None}
        dr.eval(pix, *got.values())  # one kernel: the emitter lookups are shared
        pix = np.asarray(pix)
        for ch, v in got.items():
            film[ch] += np.bincount(pix, weights=np.asarray(v, np.float64), minlength=film.shape[1])

    def _paths_in(self, st, mask) -> int:
        """The camera paths' share in the lanes ``mask``, in units of :data:`PATH_UNIT` per
        camera path (a split child carries its parent's share over its number of siblings),
        so the counts stay those of camera paths, and exact integers whatever the order."""
        import drjit as dr

        if "share" not in st:
            return int(dr.count(mask)[0]) * PATH_UNIT
        ids = dr.compress(mask)
        if dr.width(ids) == 0:
            return 0
        return int(np.asarray(dr.gather(self.mi.UInt32, st["share"], ids)).astype(np.int64).sum())

    def _replicate(self, st, counts):
        """The state with lane ``i`` repeated ``counts[i]`` times (children of one parent are
        consecutive), and each lane's child index. Child 0 keeps its parent's random stream;
        the others get streams seeded from it and their index."""
        import drjit as dr

        mi = self.mi
        counts = np.asarray(counts, np.int64)
        rep = np.repeat(np.arange(counts.size, dtype=np.uint32), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        child = (np.arange(rep.size) - first).astype(np.uint32)
        out = self._compact(st, mi.UInt32(rep))
        # on the host: an integer division in a kernel may trap on its padding lanes
        share = np.asarray(out["share"]) if "share" in out else np.full(rep.size, PATH_UNIT,
                                                                          np.uint32)
        out["share"] = mi.UInt32((share // counts[rep]).astype(np.uint32))
        c = mi.UInt32(child)
        r = out["rng"]
        c64 = mi.UInt64(c)
        fresh = mi.PCG32(dr.width(c), r.state ^ (c64 * 0x9E3779B97F4A7C15),
                         (r.inc >> 1) + c64 * 0xD1B54A32D192ED03)
        keep = c == 0
        r.state = dr.select(keep, r.state, fresh.state)
        r.inc = dr.select(keep, r.inc, fresh.inc)
        dr.eval(r.state, r.inc, c)
        return out, c

    def _wavelength_events(self, st):
        """Lanes still on all their wavelengths that meet a dispersive interface pick the one
        they follow from here.

        On the 4 lanes, ``spectral_split`` = S children take lanes 0 .. S-1 (S <= 4), each at
        weight 4 / S (S = 1: the hero wavelength alone at weight 4). On the whole fixed set
        (``all_wavelengths``) the S children take the stratified points ``(u + c) / S`` of
        the path's wavelength coordinate ``u``, each at weight 1 / S: S = K gives every
        wavelength once. Each child is a uniform pick, so the estimate is unbiased for any S.
        """
        import drjit as dr

        mi = self.mi
        K = self.n_crystals
        if not any(self._disp_medium):
            return st
        code = st["_crystal"]
        on_crystal = code <= K
        crystal = dr.select(on_crystal, code, 0)
        entering = dr.dot(st["d"], st["_n"]) < 0
        other = st["_other"] if "_other" in st else mi.UInt32(0)
        table = mi.Bool(np.asarray(self._disp_medium, bool))
        disp = dr.gather(mi.Bool, table, dr.select(entering, other, crystal)) | \
            dr.gather(mi.Bool, table, dr.select(entering, crystal, other))
        need = on_crystal & st["active"] & ~st["hero"] & disp
        need_np = np.asarray(need)
        if not need_np.any():
            return st
        S = self.settings.spectral_split
        if not self.full_set:
            S = min(S, sp.LANES)
        # within the live-path budget: as many children as fit (any S is unbiased)
        n_need = int(need_np.sum())
        S = max(1, min(S, (self.live_budget - need_np.size + n_need) // n_need))
        counts = np.where(need_np, S, 1)
        if S > 1:
            st, child = self._replicate(st, counts)
            need = dr.gather(mi.Bool, mi.Bool(need_np), mi.UInt32(
                np.repeat(np.arange(need_np.size, dtype=np.uint32), counts)))
        else:
            S = 1
            child = mi.UInt32(0)
        wl, wlw = st["wl"], st["wlw"]
        if self.full_set:
            Kw = self.settings.spectral.count
            uc = (st["u_wl"] + mi.Float(child)) * (1.0 / S)
            k = dr.minimum(mi.UInt32(uc * Kw), Kw - 1)
            lam = dr.gather(mi.Float, self.spectral._fixed_wl, k)
            w0 = dr.gather(mi.Float, self.spectral._fixed_w, k) * (sp.LANES / S)
        else:
            lam, w0 = wl[0], wlw[0]
            for c in range(1, S):
                lam = dr.select(child == c, wl[c], lam)
                w0 = dr.select(child == c, wlw[c], w0)
            w0 = w0 * (sp.LANES / S)
        z = mi.Float(0.0)
        st["wl"] = mi.UnpolarizedSpectrum(*[dr.select(need, lam, wl[i]) for i in range(sp.LANES)])
        st["wlw"] = mi.UnpolarizedSpectrum(dr.select(need, w0, wlw[0]),
                                           *[dr.select(need, z, wlw[i]) for i in range(1, sp.LANES)])
        st["hero"] = st["hero"] | need
        dr.eval(st["wl"], st["wlw"], st["hero"])
        return st
