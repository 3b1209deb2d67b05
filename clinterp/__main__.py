"""``python -m clinterp``: the same as the ``clinterp`` command."""

from .cli import main

raise SystemExit(main())
