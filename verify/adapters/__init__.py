"""Adapters: other implementations of the local model served over the interface protocol.

Each module is a protocol server (``python -m crystalbox.verify.adapters.NAME``) around one
implementation, answering ``unsupported`` where that implementation cannot
(docs/verify.md, "Other implementations"):

* :mod:`.mitsuba_fresnel`: Mitsuba 3's ``mi.fresnel_polarized`` / ``mi.refract``, isotropic
  interfaces;
* :mod:`.pyelli`: pyElli's Berreman 4x4 solver, isotropic incidence on an anisotropic
  half-space.

:mod:`.common` holds request validation, the serve loop and the polarization conversions.
"""
