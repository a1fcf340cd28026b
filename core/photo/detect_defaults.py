"""The detector's defaults the command line shows, without loading the detector
(:mod:`core.photo.detect` imports numpy and the constraint model: a ``posetrace`` that
only builds its argument parser should not pay for them)."""

#: Landmarks below this confidence are kept but disabled (core.photo.detect).
DEFAULT_MIN_CONFIDENCE = 0.5
