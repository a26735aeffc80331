"""Subcommands of the ``nnws`` command line (see :mod:`nnwarmstart.cli`)."""
