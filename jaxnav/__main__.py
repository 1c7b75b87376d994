"""``python -m jaxnav``: the ``jaxnav`` command."""

from .cli import main

raise SystemExit(main())
