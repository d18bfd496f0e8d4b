"""``python -m dualgrasp``: the command line (see :mod:`dualgrasp._cli`)."""

from ._cli import main

raise SystemExit(main())
