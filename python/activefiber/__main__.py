"""``python -m activefiber`` is the ``activefiber`` command."""

from .cli import main

raise SystemExit(main())
