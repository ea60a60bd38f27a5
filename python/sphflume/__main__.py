"""``python -m sphflume`` is the ``sphflume`` command."""

from sphflume.cli import main

raise SystemExit(main())
