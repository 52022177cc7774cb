"""The subcommands of ``unograsp``, one module each: the top floor of the package.

A command module holds only its flags, ``add_arguments(parser)``, and
``run(args) -> int``, which checks the flags, turns them into typed values and
calls library functions; the logic (and every table it prints) lives in the
library, which never imports :mod:`argparse`. :mod:`unograsp.cli` maps a
subcommand's name to its module here and imports only the one chosen. Flag
sets that two commands share sit in ``_``-prefixed modules beside them.
"""
