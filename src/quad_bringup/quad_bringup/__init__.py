"""The launcher, graph files and composition, the flight runner and the ``quad`` command."""
