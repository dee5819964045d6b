"""``python -m gearcan``: the same command line as ``gearcan``."""

from gearcan.cli import main

raise SystemExit(main())
