"""``python -m fconcepts`` runs the command-line interface."""

from fconcepts.cli import main

raise SystemExit(main())
