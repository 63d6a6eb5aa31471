"""``python -m crystalbox.verify`` is ``crystalbox verify``."""
import sys

from .cli import main

sys.exit(main())
