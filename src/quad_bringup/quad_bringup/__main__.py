"""``python -m quad_bringup``: the ``quad`` command."""
from quad_bringup.commands.main import main

raise SystemExit(main())
