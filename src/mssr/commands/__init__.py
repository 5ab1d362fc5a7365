"""Subcommands of the ``mssr`` command, one module each (see :mod:`mssr.cli`)."""
