"""The ``posetrace`` subcommands (one module per group) and their shared argument types."""


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (frame rates, sizes), else a usage error."""
    import argparse
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return v
