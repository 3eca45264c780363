"""The subcommands of ``pincal``: one module each, with ``register(subparsers)``.

:data:`pincal.cli.COMMAND_MODULES` lists them; each ``register`` adds its parser(s) and sets
``func`` to a function ``(args) -> int``.
"""
