"""The main window and its widgets: they display the :mod:`core.annotate` models and forward input."""
