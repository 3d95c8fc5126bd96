"""The ``quad`` command: ``main`` builds the parser, one module per subcommand registers
itself (``register``) and runs it (``cmd_*``)."""
