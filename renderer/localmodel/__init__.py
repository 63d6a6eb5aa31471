r"""The local model: a plane wave at a planar interface between two media.

This is the one procedure the paper's numerical tests (section 3) verify and the renderer runs at every
crystal interface. It is written once, vectorised over lanes with Dr.Jit, and generic over precision:
every function takes a :class:`crystalbox.jit.Precision` ``P`` (or arrays of its types) and traces
the same code in ``float32`` (the renderer, inside its kernels) and ``float64`` (the verification
suite and the protocol server, :mod:`crystalbox.verify.server`); the few precision-dependent choices
(iteration counts, :class:`Settings`; tolerances scaled by the machine epsilon) are made at trace time.

Physics (Born & Wolf ch. 15; Fedorov & Filippov 1976): lossless, non-magnetic media with a real
symmetric permittivity; wave vectors in units of the vacuum wavenumber (``|k| = n`` for a propagating
wave); every outgoing wave shares the incident tangential wave vector, ``k = k_t + q N`` with ``N`` the
unit normal into the incident medium. docs/local-model.md gives the method step by step, with the
accuracy the tests measure.

Modules, in the order the solve uses them
-----------------------------------------
- :mod:`.cmath`: real and complex 3-vector arithmetic over Dr.Jit lanes, the 4×4 complex solve.
- :mod:`.media`: :class:`MediumArrays` (principal inverse permittivities, axes, binormals), :func:`medium`.
- :mod:`.surface`: the index surface on the line ``k_t + q N``, one sheet at a time (sheet functions,
  their exact difference quotients, vertices, the Booker quartic).
- :mod:`.roots`: the outgoing waves' ``q`` on each side (real roots in brackets, evanescent roots).
- :mod:`.modes`: each wave's eigen-polarization and its tangential components ψ.
- :mod:`.waves`: :class:`Wave` from its ``q``, with its normal flux (slope fluxes for grazing rays).
- :mod:`.boundary`: :func:`solve`: the incident wave, the 4×4 tangential boundary conditions and the
  cross terms; :class:`Solution`, :class:`Settings`.
- :mod:`.powers`: powers and polarization transfer of a solution (Jones, Stokes, Mueller).
- :mod:`.checked`: :func:`solve_checked`, the per-lane energy check with float64 re-solves.

API
---
``medium(P, n, axes, isotropic=None)`` builds :class:`MediumArrays` from principal indices sorted
ascending (``n_alpha <= n_beta <= n_gamma``) and their axes.
``solve(P, incident, transmitted, normal, wave_normal, e1=..., mode=...)`` returns :class:`Solution`
with four :class:`Wave` slots, ``reflected`` and ``transmitted`` × ``fast`` and ``slow`` (in an
isotropic medium the slots are the s and p components of one wave). Polarization transfer: for each
wave, ``amplitudes`` holds one complex amplitude per incident basis state (isotropic incidence: the
states ``e1`` and ``e2 = wave_normal × e1``; anisotropic incidence: the one incident mode), normalised
so that ``|a|² · flux_ratio`` is the power. :func:`power`, :func:`power_row`, :func:`iso_jones`,
:func:`iso_stokes`, :func:`iso_mueller` and :func:`mode_stokes_out` turn these into what the renderer
and the protocol need; :func:`degenerate_rebasis` picks the protocol's eigenwaves at an exactly
degenerate wave normal. ``solve_checked(P, ..., outputs=f)`` is ``f(solve(...))`` with the float32
lanes that fail energy conservation re-solved in float64. :func:`sheet_eigenvalue` and
:func:`phase_index` give a wave normal's index on either sheet.
"""
from .boundary import Settings, Solution, solve
from .checked import CHECK_TOLERANCE, solve_checked
from .media import MediumArrays, medium
from .powers import (degenerate_rebasis, incident_coherency, iso_jones, iso_mueller, iso_stokes,
                     mode_stokes_out, power, power_row)
from .surface import phase_index, sheet_eigenvalue
from .waves import GRAZING_RAY_COS, SIDES, SLOTS, Wave

__all__ = [
    "CHECK_TOLERANCE", "GRAZING_RAY_COS", "SIDES", "SLOTS", "MediumArrays", "Settings", "Solution", "Wave",
    "degenerate_rebasis", "incident_coherency", "iso_jones", "iso_mueller", "iso_stokes", "medium",
    "mode_stokes_out", "phase_index", "power", "power_row", "sheet_eigenvalue", "solve", "solve_checked",
]
