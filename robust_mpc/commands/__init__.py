"""Sub-commands of the ``robust-mpc`` command line (one module each).

A command module defines ``HELP: str``, ``add_arguments(parser)`` and ``run(args) -> int``.
Heavy imports belong inside ``run`` so that ``robust-mpc --help`` stays light.
"""
