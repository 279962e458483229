"""``python -m layeranim_rs`` runs the command line."""

from layeranim_rs.cli import main

raise SystemExit(main())
