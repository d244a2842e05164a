"""``python -m ltvmpc`` runs the command line."""

from .cli import main

raise SystemExit(main())
