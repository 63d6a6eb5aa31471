"""Optical media: materials (from ``data/materials``) and oriented media.

A *material* gives principal refractive indices as functions of the vacuum
wavelength (constant or a Sellmeier formula). A *medium* is a material in an
orientation: its principal axes in the world frame. Every medium reduces to a
real symmetric permittivity tensor ``epsilon`` (relative, non-magnetic), which
is what the local model (:mod:`crystalbox.renderer.localmodel`) consumes, as
principal inverse permittivities ``eta_i = 1 / n_i**2`` with axes.

Conventions (Born & Wolf, ch. 15):

* biaxial principal indices ``n_alpha < n_beta < n_gamma`` along the crystal
  frame axes x, y, z;
* uniaxial: ``n_o`` across, ``n_e`` along the optic axis ``c``;
* the Sellmeier form ``n^2 = A + sum_i B_i lambda^2 / (lambda^2 - C_i)`` with
  lambda in micrometres.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .errors import UserError
from .paths import data_path

KINDS = ("isotropic", "uniaxial", "biaxial")
_INDEX_KEYS = {"isotropic": ("n",), "uniaxial": ("o", "e"), "biaxial": ("alpha", "beta", "gamma")}


@dataclass(frozen=True)
class IndexFormula:
    """One principal index as a function of vacuum wavelength (nm).

    Either constant (``n``) or Sellmeier (``A``, ``B``, ``C`` with C in µm²).
    """

    n: float | None = None
    A: float = 1.0
    B: tuple[float, ...] = ()
    C: tuple[float, ...] = ()

    @property
    def dispersive(self) -> bool:
        return self.n is None

    def __call__(self, wavelength_nm):
        """Refractive index at ``wavelength_nm`` (scalar or NumPy array)."""
        if self.n is not None:
            return self.n + 0.0 * np.asarray(wavelength_nm, dtype=float)
        lam2 = (np.asarray(wavelength_nm, dtype=float) * 1e-3) ** 2
        n2 = self.A + sum(b * lam2 / (lam2 - c) for b, c in zip(self.B, self.C))
        return np.sqrt(n2)

    def dr(self, wavelength_nm, Float):
        """The same formula on Dr.Jit arrays of type ``Float`` (for the tracer)."""
        import drjit as dr

        if self.n is not None:
            return Float(self.n) + 0 * wavelength_nm
        lam2 = dr.square(wavelength_nm * 1e-3)
        n2 = Float(self.A)
        for b, c in zip(self.B, self.C):
            n2 = n2 + b * lam2 / (lam2 - c)
        return dr.sqrt(n2)


@dataclass(frozen=True)
class Absorption:
    """Absorption coefficient per principal axis (1/mm), tabulated over wavelength.

    For a mode with unit electric field ``e`` the coefficient is
    ``sum_i alpha_i |e . a_i|^2`` (weak-absorption limit), which gives
    dichroism/pleochroism.
    """

    wavelength_nm: tuple[float, ...]
    per_mm: tuple[tuple[float, ...], ...]  # one row per principal index

    def __call__(self, wavelength_nm):
        wl = np.asarray(wavelength_nm, dtype=float)
        return np.stack([np.interp(wl, self.wavelength_nm, row) for row in self.per_mm])


@dataclass(frozen=True)
class Material:
    name: str
    kind: str
    indices: tuple[IndexFormula, ...]  # ordered as _INDEX_KEYS[kind]
    source: str = ""
    description: str = ""
    valid_nm: tuple[float, float] | None = None
    absorption: Absorption | None = None
    reference: tuple[tuple[float, ...], ...] = ()
    reference_tolerance: float = 0.0
    path: str | None = None

    @property
    def dispersive(self) -> bool:
        return any(f.dispersive for f in self.indices)

    @property
    def anisotropic(self) -> bool:
        return self.kind != "isotropic"

    @property
    def absorbing(self) -> bool:
        return self.absorption is not None

    def principal_indices(self, wavelength_nm):
        """(n_1, n_2, n_3) along the crystal-frame axes x, y, z.

        Isotropic: (n, n, n). Uniaxial: (n_o, n_o, n_e) with the optic axis
        along z. Biaxial: (n_alpha, n_beta, n_gamma).
        """
        vals = [f(wavelength_nm) for f in self.indices]
        if self.kind == "isotropic":
            return (vals[0], vals[0], vals[0])
        if self.kind == "uniaxial":
            return (vals[0], vals[0], vals[1])
        return tuple(vals)

    def check_wavelength(self, wavelength_nm) -> None:
        if self.valid_nm is None:
            return
        wl = np.asarray(wavelength_nm, dtype=float)
        lo, hi = self.valid_nm
        if np.any(wl < lo) or np.any(wl > hi):
            raise UserError(
                f"wavelength {wl.min():g}-{wl.max():g} nm is outside the range "
                f"{lo:g}-{hi:g} nm where the dispersion formula of '{self.name}' is valid",
                file=self.path,
            )


def _parse_formula(spec, where: str, field_name: str) -> IndexFormula:
    if not isinstance(spec, dict):
        raise UserError("expected a table with 'n' or 'sellmeier'", file=where, field=field_name)
    if "n" in spec:
        n = spec["n"]
        if not isinstance(n, (int, float)) or not (n >= 1.0):
            raise UserError(f"expected a refractive index >= 1, got {n!r}", file=where,
                            field=f"{field_name}.n")
        return IndexFormula(n=float(n))
    if "sellmeier" in spec:
        s = spec["sellmeier"]
        try:
            A = float(s.get("A", 1.0))
            B = tuple(float(b) for b in s["B"])
            C = tuple(float(c) for c in s["C"])
        except (KeyError, TypeError, ValueError, AttributeError):
            raise UserError("expected sellmeier = { A = number, B = [numbers], C = [numbers] }",
                            file=where, field=f"{field_name}.sellmeier") from None
        if len(B) != len(C) or not B:
            raise UserError("B and C must be non-empty lists of equal length", file=where,
                            field=f"{field_name}.sellmeier")
        return IndexFormula(A=A, B=B, C=C)
    raise UserError("expected 'n = number' or 'sellmeier = {A, B, C}'", file=where, field=field_name)


def material_from_dict(doc: dict, where: str = "<inline material>") -> Material:
    """Build a :class:`Material` from a parsed TOML table (a file or an inline scene table)."""
    kind = doc.get("kind")
    if kind not in KINDS:
        raise UserError(f"expected one of {', '.join(KINDS)}, got {kind!r}", file=where, field="kind")
    index = doc.get("index")
    if not isinstance(index, dict):
        raise UserError(f"missing [index] table with {', '.join(_INDEX_KEYS[kind])}", file=where,
                        field="index")
    formulas = []
    for key in _INDEX_KEYS[kind]:
        if key not in index:
            raise UserError(f"a {kind} material needs index.{key}", file=where, field=f"index.{key}")
        formulas.append(_parse_formula(index[key], where, f"index.{key}"))
    unknown = set(index) - set(_INDEX_KEYS[kind])
    if unknown:
        raise UserError(f"unknown index entries {sorted(unknown)} for a {kind} material "
                        f"(expected {', '.join(_INDEX_KEYS[kind])})", file=where, field="index")
    if kind == "biaxial":
        # principal indices must be ordered alpha < beta < gamma (checked at 589.3 nm)
        n = [f(589.3) for f in formulas]
        if not (n[0] < n[1] < n[2]):
            raise UserError(f"biaxial indices must satisfy alpha < beta < gamma, got {n}",
                            file=where, field="index")
    absorption = None
    if "absorption" in doc:
        a = doc["absorption"]
        try:
            wl = tuple(float(x) for x in a["wavelength_nm"])
            rows = tuple(tuple(float(x) for x in a[key]) for key in _INDEX_KEYS[kind])
        except (KeyError, TypeError, ValueError):
            raise UserError("expected wavelength_nm = [...] and one list per principal index "
                            f"({', '.join(_INDEX_KEYS[kind])}) in 1/mm", file=where,
                            field="absorption") from None
        if any(len(r) != len(wl) for r in rows) or any(x < 0 for r in rows for x in r):
            raise UserError("absorption lists must match wavelength_nm in length and be >= 0",
                            file=where, field="absorption")
        if kind == "isotropic":
            rows = rows * 3
        elif kind == "uniaxial":
            rows = (rows[0], rows[0], rows[1])
        absorption = Absorption(wl, rows)
    ref = doc.get("reference", {})
    valid = doc.get("valid_nm")
    return Material(
        name=str(doc.get("name", Path(where).stem)),
        kind=kind,
        indices=tuple(formulas),
        source=str(doc.get("source", "")),
        description=str(doc.get("description", "")),
        valid_nm=tuple(float(v) for v in valid) if valid else None,
        absorption=absorption,
        reference=tuple(tuple(float(x) for x in row) for row in ref.get("values", ())),
        reference_tolerance=float(ref.get("tolerance", 0.0)),
        path=where,
    )


def materials_dir() -> Path:
    return data_path("materials")


def list_materials() -> list[str]:
    return sorted(p.stem for p in materials_dir().glob("*.toml"))


@lru_cache(maxsize=None)
def load_material(name: str) -> Material:
    """Load a bundled material by name (``data/materials/<name>.toml``)."""
    path = materials_dir() / f"{name}.toml"
    if not path.is_file():
        raise UserError(f"unknown material {name!r}; bundled materials are: "
                        f"{', '.join(list_materials())}")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"invalid TOML: {exc}", file=str(path)) from None
    return material_from_dict(doc, str(path))


# ----------------------------------------------------------------------------- orientation

def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n == 0:
        raise ValueError(f"not a direction: {v.tolist()}")
    return v / n


def rotation_matrix(axis, angle_deg: float) -> np.ndarray:
    """Rotation by ``angle_deg`` about ``axis`` (right-handed, Rodrigues)."""
    k = _unit(axis)
    a = math.radians(angle_deg)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * (K @ K)


def axes_from_optic_axis(c, reference=None) -> np.ndarray:
    """Orthonormal principal axes (rows x, y, z) with z along the optic axis ``c``."""
    z = _unit(c)
    ref = np.asarray(reference if reference is not None else [1.0, 0.0, 0.0], dtype=float)
    if abs(np.dot(ref, z)) > 0.9:
        ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = _unit(ref - np.dot(ref, z) * z)
    y = np.cross(z, x)
    return np.array([x, y, z])


def orthonormalize_axes(axes) -> np.ndarray:
    """Check and return principal axes given as rows (x, y, z); must be orthonormal, right-handed."""
    A = np.asarray(axes, dtype=float)
    if A.shape != (3, 3):
        raise ValueError("principal axes must be three 3-vectors")
    A = np.array([_unit(a) for a in A])
    if np.max(np.abs(A @ A.T - np.eye(3))) > 1e-6:
        raise ValueError("principal axes are not orthogonal")
    if np.linalg.det(A) < 0:
        A[2] = -A[2]
    # polish to machine orthogonality (Gram-Schmidt keeping x, then y)
    x = A[0]
    y = _unit(A[1] - np.dot(A[1], x) * x)
    return np.array([x, y, np.cross(x, y)])


@dataclass(frozen=True)
class Medium:
    """A material in an orientation: principal axes as rows in the world frame."""

    material: Material
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def kind(self) -> str:
        return self.material.kind

    def principal_indices(self, wavelength_nm):
        return self.material.principal_indices(wavelength_nm)

    def epsilon(self, wavelength_nm: float) -> np.ndarray:
        """Relative permittivity tensor in the world frame at one wavelength."""
        n = np.array([float(x) for x in self.principal_indices(wavelength_nm)])
        return self.axes.T @ np.diag(n**2) @ self.axes

    def optic_axes(self, wavelength_nm: float) -> np.ndarray:
        """The optic axes (binormals) in the world frame, as rows; one for uniaxial, none for isotropic."""
        n = np.array([float(x) for x in self.principal_indices(wavelength_nm)])
        if self.kind == "isotropic":
            return np.zeros((0, 3))
        if self.kind == "uniaxial":
            return self.axes[2:3].copy()
        eta = 1.0 / n**2
        V = math.atan2(math.sqrt(eta[0] - eta[1]), math.sqrt(eta[1] - eta[2]))
        x, z = self.axes[0], self.axes[2]
        return np.array([math.cos(V) * z + math.sin(V) * x, math.cos(V) * z - math.sin(V) * x])


def binormal_half_angle(n_alpha: float, n_beta: float, n_gamma: float) -> float:
    """V_z (radians): the binormals' angle from the z (gamma) axis, tan² V_z = (na⁻²-nb⁻²)/(nb⁻²-ng⁻²)."""
    ea, eb, eg = 1 / n_alpha**2, 1 / n_beta**2, 1 / n_gamma**2
    return math.atan2(math.sqrt(ea - eb), math.sqrt(eb - eg))


def conical_refraction_angle(n_alpha: float, n_beta: float, n_gamma: float) -> float:
    """χ (radians): full apex angle of the cone of internal conical refraction.

    tan χ = n_β² √((n_α⁻² − n_β⁻²)(n_β⁻² − n_γ⁻²))  (Born & Wolf §15.3.4).
    """
    ea, eb, eg = 1 / n_alpha**2, 1 / n_beta**2, 1 / n_gamma**2
    return math.atan(n_beta**2 * math.sqrt((ea - eb) * (eb - eg)))
