"""Subcommands of the ``dtviewer`` command line, one module each (``register(subparsers)``)."""
