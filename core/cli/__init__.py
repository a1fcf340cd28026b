"""The ``posetrace`` command line: :func:`core.cli.main.main` and one module per command group."""
