"""The test collection as a static site (the paper's section 6), and its results store.

Modules: :mod:`.catalogue` (the tests the site lists), :mod:`.store` (the SQLite results store),
:mod:`.records` (reading verify records), :mod:`.contribute` (``site add``, ``site add-test``),
:mod:`.renders` (reference images, the Mitsuba export and twin, photos), :mod:`.pages` (HTML),
:mod:`.build` (``site build``), :mod:`.cli`. See docs/site.md.
"""
