"""posetrace core: everything that is not Qt (numpy, scipy, OpenCV)."""

__version__ = "0.1.0"
