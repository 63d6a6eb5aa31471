"""The numerical test suite: the paper's section 3, energy conservation and the hard cases.

Debelov & Kozlov (section 3) treat a renderer's *local model* as a procedure: an incident
wave, an interface normal and two media in; reflected and refracted waves with
directions, powers and polarization states out. This package holds the catalogue of tests
on that procedure, run through the interface protocol (docs/interface-protocol.md). Each
:class:`Check` has an id, the paper section it comes from, the statement it tests, a
tolerance, and reports the worst error over its cases.

Expected values come from :mod:`crystalbox.verify.closed_forms` and from published
numbers (Ghosh 1999 for calcite; the paper's own figures where docs/errata.md corrects
them), never from the model under test.

API:

* :func:`run_suite` (session, :class:`Config`, select, progress) -> list of :class:`Result`,
  one per check in catalogue order;
* :func:`catalogue` -> every (case set, check), the ``all.*`` laws last with case set None;
* :func:`case_set_requests` (index into :data:`CASE_SETS`, :class:`Config`) -> the
  (requests, data) chunks of one case set exactly as the suite sends them.

Modules: :mod:`.framework` (checks, case sets, outcomes, verdicts), :mod:`.cases` (building
requests), one module per group of case sets (:mod:`.snell`, :mod:`.tir`, :mod:`.brewster`,
:mod:`.birefringence`, :mod:`.energy`, :mod:`.hard`, :mod:`.protocol_checks`), the laws
checked on every answer (:mod:`.laws`), and :mod:`.suite`, which orders and runs them.
"""
from .framework import CaseSet, Check, Config, Outcome, Result
from .suite import CASE_SETS, UNIVERSAL, case_set_requests, catalogue, run_suite

__all__ = ["CASE_SETS", "UNIVERSAL", "CaseSet", "Check", "Config", "Outcome", "Result", "case_set_requests",
           "catalogue", "run_suite"]
