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


def rest_frame(text: str) -> int | str:
    """argparse type of ``--rest-frame``: a frame number (0 = the first) or ``offsets``."""
    import argparse

    if text == "offsets":
        return text
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a frame number (0 = the first) or 'offsets', got {text!r}"
        ) from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def add_foreign_options(p) -> None:
    """``--map`` and ``--rest-frame``: how a foreign BVH skeleton is read (docs/mocap.md)."""
    p.add_argument(
        "--map",
        metavar="M.json",
        help="joint mapping file for BVH skeletons the naming tables do not know (docs/mocap.md)",
    )
    p.add_argument(
        "--rest-frame",
        type=rest_frame,
        metavar="N",
        help="BVH frame where the figure stands in its T- or A-pose (0 = the first; "
        "'offsets': the skeleton's zero pose); default: found",
    )


def joint_map_of(args):
    """The :class:`core.mocap.schemes.JointMap` of ``--map``, or None."""
    if not getattr(args, "map", None):
        return None
    from core.mocap.schemes import load_joint_map

    return load_joint_map(args.map)


def add_rest_option(p) -> None:
    """``--rest``: the rest pose of the BVH files a command writes (core.export)."""
    p.add_argument(
        "--rest",
        choices=["cmu", "tpose"],
        default="cmu",
        help="rest pose of the BVH skeleton (the poses are the same): cmu (default: the "
        "character's own, CMU's ASF rest) or tpose (the standard T-pose retargeting tools "
        "expect: legs straight down, the root at hip height over the floor; the window's "
        "default)",
    )
