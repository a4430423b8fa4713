"""``python -m astw``: the command line (see ``astw --help``)."""

from .cli import main

raise SystemExit(main())
