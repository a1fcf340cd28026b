"""``posetrace data stats|build|character|inspect|write-foreign`` and ``posetrace convert``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core.cli.args import add_foreign_options, add_rest_option, joint_map_of, positive_float
from core.errors import DatasetError


def register(commands, bench) -> None:
    data = commands.add_parser("data", help="inspect and convert motion-capture data")
    sub = data.add_subparsers(dest="data_command", metavar="ACTION")
    data.set_defaults(func=lambda a: (data.print_help(), 0)[1])

    p = sub.add_parser("stats", help="clips, frames, subjects, seconds (as stored)")
    p.add_argument("path", help="mocap file, folder or archive (.zip/.tar/.tar.xz ...)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_stats)

    p = sub.add_parser("build", help="convert every clip into a pose database (.npz)")
    p.add_argument("path", help="mocap file, folder or archive")
    p.add_argument("-o", "--output", required=True, help="output .npz")
    p.add_argument(
        "--fps", type=positive_float, default=30.0, help="resample to this rate (default 30)"
    )
    p.add_argument("--character", help="character JSON (default: the shipped one)")
    add_foreign_options(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser(
        "inspect",
        help="how a BVH's skeleton is read: naming scheme, joints used/ignored/unmapped, rest",
        description="Read one BVH as posetrace convert and data build would and print what "
        "its skeleton was recognised as: the naming scheme, the joint of every body part, "
        "the joints ignored (fingers, twist bones, ends) and those no table knows, the rest "
        "pose calibrated on, the up axis and the unit. A starting point for a joint mapping "
        "file (docs/mocap.md).",
    )
    p.add_argument("path", help="a .bvh file")
    add_foreign_options(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_inspect)

    p = sub.add_parser(
        "write-foreign",
        help="write poses of a database onto a foreign skeleton (BVH per clip), for tests",
        description="Write the clips of a pose database (or of some subjects) onto one of "
        "the foreign figures of core.retarget.figures (other joint names, proportions, rest "
        "poses, channel orders, units, up axes), one BVH per clip, and read each back as "
        "data build would: the round trip (cm) says what the figure cannot hold. This is "
        "how the foreign test sets of docs/mocap.md were made.",
    )
    p.add_argument("data", help="pose database .npz")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--figure", required=True, help="figure name (see --list)")
    p.add_argument("--subjects", nargs="+", metavar="S", help="only these subjects' clips")
    p.add_argument("--max-clips", type=int, help="at most this many clips")
    p.add_argument(
        "--poses",
        metavar="P.npz",
        help="also save the poses read back, in the database's order: a test set paired "
        "with its held-out poses (eval --test-data P.npz draws the same poses)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_write_foreign)

    p = sub.add_parser(
        "character",
        help="build the character (rest geometry, joint limits) from CMU data",
        description="Average the training subjects' ASF skeletons, convert the data, learn "
        "joint limits from the training poses, and write the character JSON.",
    )
    p.add_argument("path", help="CMU mocap folder or archive with ASF/AMC files")
    p.add_argument("-o", "--output", required=True, help="output character JSON")
    p.add_argument("--fps", type=positive_float, default=30.0)
    p.set_defaults(func=cmd_character)

    p = sub.add_parser(
        "proportions",
        help="measure the spread of body proportions among the training subjects (ASF)",
        description="Per segment, the standard deviation of the log length scale among the "
        "training subjects' ASF skeletons (after their overall size), and of the size: the "
        "adult proportion prior (resources/proportions.json).",
    )
    p.add_argument("path", help="CMU mocap folder or archive with ASF files")
    p.add_argument("-o", "--output", help="write the spread JSON here")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_proportions)

    p = commands.add_parser("convert", help="convert one clip (AMC or BVH) to the character's BVH")
    p.add_argument("input", help="IN.amc (its ASF next to it, or --asf) or IN.bvh")
    p.add_argument("-o", "--output", required=True, help="OUT.bvh")
    p.add_argument("--asf", help="ASF skeleton for an AMC input")
    p.add_argument(
        "--fps", type=positive_float, default=None, help="resample (default: keep all frames)"
    )
    p.add_argument("--unit", choices=["cm", "m"], default="cm", help="BVH length unit")
    add_rest_option(p)
    add_foreign_options(p)
    p.set_defaults(func=cmd_convert)


def _character(path: str | None):
    from core.body.skeleton import Character, default_character

    return Character.load(path) if path else default_character()


def cmd_stats(args: argparse.Namespace) -> int:
    from core.data.dataset import stats

    s = stats(args.path, progress=sys.stderr.isatty())
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['clips']} clips, {s['frames']} frames, {s['subjects']} subjects, {s['seconds']} s")
    if s["clips_without_subject"]:
        print(f"  ({s['clips_without_subject']} clips name no subject)")
    for key in ("by_format", "by_skeleton"):
        print(f"{key.replace('_', ' ')}:")
        for fmt, b in s[key].items():
            print(
                f"  {fmt:18s} {b['clips']:5d} clips {b['frames']:8d} frames {b['subjects']:3d} subj"
            )
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    from core.data.dataset import build_database
    from core.util.fileio import refuse_overwriting_input

    refuse_overwriting_input(args.output, (args.path, args.character), DatasetError, "database")
    ch = _character(args.character)
    db, rep = build_database(
        args.path,
        ch,
        fps=args.fps,
        progress=True,
        log=lambda m: print(m, file=sys.stderr),
        joint_map=joint_map_of(args),
        rest_frame=args.rest_frame,
    )
    db.save(args.output)
    out = rep.as_dict()
    out.update(
        {
            "output": str(args.output),
            "poses": len(db),
            "fps": args.fps,
            "subjects": len(set(db.clip_subjects.tolist()) - {""}),  # "": names no subject
        }
    )
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"read {rep.clips_read} clips ({rep.frames_stored} frames stored), "
            f"skipped {len(rep.clips_failed)}"
            + (
                f" (and {len(rep.skeletons_failed)} unreadable ASF skeletons)"
                if rep.skeletons_failed
                else ""
            )
            + f"; kept {rep.frames_kept} poses at {args.fps} fps -> {args.output}"
            + (f"; {len(rep.warnings)} warnings (above)" if rep.warnings else "")
        )
    return 0


def cmd_character(args: argparse.Namespace) -> int:
    from core.data.character_build import build_default_character

    ch, summary = build_default_character(args.path, fps=args.fps, progress=True)
    ch.save(args.output)
    print(json.dumps(summary))
    return 0


def cmd_proportions(args: argparse.Namespace) -> int:
    from core.body.proportions import write_spread
    from core.data.subjects import spread_from_data

    d = spread_from_data(args.path)
    if args.output:
        write_spread(args.output, d)
    if args.json:
        print(json.dumps({k: v for k, v in d.items() if k != "per_subject"}))
    else:
        print(f"{len(d['subjects'])} subjects; log-scale standard deviation (%):")
        for k, v in d["log_sd"].items():
            print(f"  {k:10s} {100 * v:5.1f}")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from core.data.convert import convert_clip
    from core.util.fileio import refuse_overwriting_input

    refuse_overwriting_input(args.output, (args.input, args.asf), DatasetError, "BVH")
    rep: dict = {}
    n = convert_clip(
        Path(args.input),
        Path(args.output),
        asf=args.asf,
        fps=args.fps,
        unit=args.unit,
        report=rep,
        rest=args.rest,
        joint_map=joint_map_of(args),
        rest_frame=args.rest_frame,
    )
    note = []
    if rep["reference_frames_skipped"]:
        k = rep["reference_frames_skipped"]
        note.append(f"skipped {k} leading reference frame{'s' if k > 1 else ''} (T-pose / blank)")
    if args.fps and args.fps > rep["source_fps"]:
        note.append(f"--fps {args.fps:g} is above the source rate: kept every frame")
    print(
        f"wrote {n} frames at {rep['fps']:g} fps to {args.output} (source: "
        f"{rep['source_frames']} frames at {rep['source_fps']:g} fps"
        + "".join(f"; {t}" for t in note)
        + ")"
    )
    if rep.get("skeleton"):
        print(_skeleton_line(rep["skeleton"]))
        for w in rep["skeleton"].get("warnings", []):
            print(f"posetrace: warning: {args.input}: {w}", file=sys.stderr)
    return 0


def _skeleton_line(info: dict) -> str:
    """One line on how a BVH skeleton was read."""
    out = f"skeleton: {info.get('scheme', '?')}; rest: {info.get('rest', '?')}"
    if "up" in info:
        out += f"; up {info['up']}, unit {info['unit']}"
    if info.get("ignored"):
        out += f"; {len(info['ignored'])} joints not used (fingers, twist bones, ends...)"
    if info.get("unmapped"):
        out += f"; not recognised (unused): {', '.join(info['unmapped'])}"
    return out


def cmd_inspect(args: argparse.Namespace) -> int:
    from core.mocap.bvh import read_bvh
    from core.retarget.retarget import bvh_to_poses

    ch = _character(None)
    motion = read_bvh(args.path)
    info: dict = {}
    X, first = bvh_to_poses(
        motion, ch, joint_map=joint_map_of(args), rest_frame=args.rest_frame, info=info
    )
    from core.retarget.retarget import zero_pose_geometry
    from core.retarget.schemes import map_skeleton

    sm = map_skeleton(list(motion.skeleton.names), motion.source, joint_map_of(args))
    info.update(
        zero_pose=zero_pose_geometry(motion, sm, info.get("up", "y")),
        file=str(args.path),
        frames=int(motion.num_frames),
        fps=round(float(motion.fps), 4),
        poses=int(len(X)),
        reference_frames_skipped=int(first),
    )
    for w in info.get("warnings", []):
        print(f"posetrace: warning: {args.path}: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"{args.path}: {motion.num_frames} frames at {motion.fps:g} fps, {len(X)} poses")
    print(_skeleton_line(info))
    for role, joints in info.get("roles", {}).items():
        print(f"  {role:16s} {', '.join(joints)}")
    z = info["zero_pose"]
    print(
        f"zero pose: legs {z['legs_from_vertical_deg']} degrees from vertical, arms "
        f"{z['arms_below_level_deg']} below level, root at height {z['root_height']}, "
        f"lowest point {z['lowest_point']} (file units)"
    )
    for line in _calibration_lines(info.get("calibration")):
        print(line)
    return 0


def _calibration_lines(cal: dict | None) -> list[str]:
    """The calibration chosen and its quality, in words (``data inspect``)."""
    if not cal:
        return []
    out = [
        f"calibration: {cal['method']}"
        + (f" (frame {cal['frame']})" if cal["frame"] is not None else "")
    ]
    m = cal["check"]["measures_deg"]
    what = "the calibration pose" if cal["method"] != "derived" else "the zero pose"
    out.append(
        f"  {what}: {'a T- or A-pose' if cal['check']['passed'] else 'no T- or A-pose'} "
        f"(knees bent {m.get('knee_bend')}, elbows bent {m.get('elbow_bend', '-')}, legs "
        f"{m.get('leg_from_down')} from down, arms {m.get('arm_from_down')} from down and "
        f"{m.get('arm_from_side')} from sideways, degrees)"
    )
    if cal.get("frame_0_dropped"):
        out.append("  frame 0 is a calibration frame before the motion: not a pose")
    out.append(f"  sides: {cal['sides']}")
    for limb, h in cal.get("hinges", {}).items():
        if h["axis_from_motion"]:
            twist = f", the upper bone turned {h['twist_deg']} degrees" if "twist_deg" in h else ""
            out.append(
                f"  {limb.replace('_', ' ')}: flexion axis from {h['bent_frames']} bent frames, "
                f"spread {h['axis_spread_deg']} degrees{twist}"
            )
        else:
            out.append(
                f"  {limb.replace('_', ' ')}: bent in {h['bent_frames']} frames only: its axis "
                "is the calibration's"
            )
    return out


def cmd_write_foreign(args: argparse.Namespace) -> int:
    from core.data.dataset import PoseDatabase
    from core.evaluation.foreign import write_foreign_set
    from core.retarget.figures import FIGURES

    if args.figure not in FIGURES:
        raise DatasetError(
            f"--figure: unknown figure {args.figure!r} (figures: {', '.join(FIGURES)})"
        )
    db = PoseDatabase.load(args.data)
    ch = _character(None)
    rep = write_foreign_set(
        db,
        ch,
        FIGURES[args.figure],
        Path(args.output),
        subjects=args.subjects,
        max_clips=args.max_clips,
        log=None if args.json else (lambda m: print(m, file=sys.stderr)),
        poses_out=Path(args.poses) if args.poses else None,
    )
    if args.json:
        print(json.dumps(rep))
    else:
        print(
            f"wrote {rep['clips']} clips ({rep['frames']} frames) on {args.figure} to "
            f"{args.output}; read back: mean {rep['roundtrip_cm']['mean']} cm, p95 "
            f"{rep['roundtrip_cm']['p95']} cm, max {rep['roundtrip_cm']['max']} cm per joint"
        )
    return 0


__all__ = ["register", "DatasetError"]
