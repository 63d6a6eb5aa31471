"""crystalbox's bundled data: ``materials/*.toml`` and ``scenes/*.toml``.

A package only so that the import system finds it in every kind of install (an editable
checkout or a wheel), through :func:`crystalbox.paths.data_dir`.
"""
