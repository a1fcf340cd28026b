"""posetrace desktop application (PySide6). Imports :mod:`core`; never re-implements math."""
