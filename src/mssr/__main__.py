"""``python -m mssr``: the same as the ``mssr`` command."""

from mssr.cli import main

raise SystemExit(main())
