"""crystalbox.study: what accuracy costs in time."""
