"""Render a "photo of a posed toy": a wooden mannequin in a held-out motion-capture
pose, for the shipped sample photo and the README screenshot.

``python -m app.render.sample_photo --data poses.npz -o resources/photos/mannequin.jpg``
picks a pose of a test subject (never trained on), renders it through a camera with
the default focal length (image diagonal) from a slightly raised, turned viewpoint,
and writes the image with a JSON sidecar naming the pose (subject, index) and the
camera, so a test or a reader can compare a solve against the truth.

``python -m app.render.sample_photo --data poses.npz --proportions chibi -o DIR`` renders the
rendered-truth cases of ``posetrace eval --proportions`` (:func:`core.evaluation.proportions.cases`:
a chibi figurine, a child, a heroic figure, an adult; held-out poses, random plausible
cameras) as mannequins of their own proportions, ``DIR/chibi_00.jpg`` ..., each with a
sidecar holding the true pose, proportions (scales) and camera.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character, default_character
from core.geometry.camera import PinholeCamera, look_at

#: Limb thickness (radius, metres) by bone, roughly an artist's wooden mannequin.
RADIUS = {
    "femur": 0.065,
    "tibia": 0.048,
    "foot": 0.035,
    "toes": 0.03,
    "humerus": 0.042,
    "radius": 0.035,
    "hand": 0.03,
    "wrist": 0.03,
    "fingers": 0.02,
    "thumb": 0.015,
    "clavicle": 0.04,
    "lowerback": 0.11,
    "upperback": 0.12,
    "thorax": 0.12,
    "lowerneck": 0.045,
    "upperneck": 0.04,
    "head": 0.1,
    "hipjoint": 0.09,
}
WOOD = (0.78, 0.6, 0.4)


def _radius(name: str) -> float:
    for key, r in RADIUS.items():
        if name.endswith(key) or name == key:
            return r
    return 0.04


def photo_camera(P: np.ndarray, width: int, height: int, azimuth: float, elevation: float):
    """The default focal (diagonal), looking at the figure from (azimuth, elevation)
    degrees at the distance where it fills 80% of the image height."""
    f = math.hypot(width, height)
    centre = 0.5 * (P.min(0) + P.max(0))
    extent = float(P[:, 1].max() - P[:, 1].min()) + 0.3
    dist = f * extent / (0.8 * height)
    az, el = math.radians(azimuth), math.radians(elevation)
    eye = centre + dist * np.array(
        [math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)]
    )
    R, t = look_at(eye, centre)
    return PinholeCamera(width, height, f, R=R, t=t)


def render_mannequin(
    ch: Character, x: np.ndarray, cam: PinholeCamera, face: bool = False
) -> np.ndarray:
    """(H, W, 3) uint8 RGB: the pose as a wooden mannequin on a floor before a wall.

    A figure of other proportions (:func:`core.body.proportions.scaled_character`) is drawn
    with its own lengths: the head sphere grows with the head, limbs thicken with the
    square root of their length scale (a figurine's limbs are short and stubby).
    ``face``: a nose and two dark eyes on the head's front (a detector tells front
    from back by the face; a faceless mannequin it often mirrors)."""
    return render_mannequins([(ch, x)], cam, face)


def render_mannequins(
    figures: list[tuple[Character, np.ndarray]], cam: PinholeCamera, face: bool = False
) -> np.ndarray:
    """:func:`render_mannequin` of several figures in one frame (a person and a
    bystander: ``posetrace eval --effort``'s two-person cases), on one floor under the
    lowest of them."""
    import trimesh

    from app.render.render3d import import_pyrender

    pyrender = import_pyrender()
    scene = pyrender.Scene(bg_color=(0.86, 0.84, 0.8, 1.0), ambient_light=(0.28, 0.27, 0.26))
    wood = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=(*np.power(WOOD, 2.2), 1.0), metallicFactor=0.0, roughnessFactor=0.6
    )
    floor_y = np.inf
    for ch, x in figures:
        P, R = K.world_transforms(ch, x)
        floor_y = min(floor_y, float(P[:, 1].min()) - 0.03)
        _add_figure(scene, pyrender, ch, P, R, wood)
        if face:
            _add_face(scene, pyrender, ch, P, R, wood)
    floor = trimesh.creation.box((8.0, 0.02, 8.0))
    floor.apply_translation((0.0, floor_y - 0.01, 0.0))
    scene.add(
        pyrender.Mesh.from_trimesh(
            floor,
            material=pyrender.MetallicRoughnessMaterial(
                baseColorFactor=(0.45, 0.42, 0.38, 1.0), metallicFactor=0.0, roughnessFactor=0.9
            ),
        )
    )
    intr = cam.gl_intrinsics()
    camera = pyrender.IntrinsicsCamera(
        fx=intr["fx"], fy=intr["fy"], cx=intr["cx"], cy=intr["cy"], znear=0.05, zfar=100.0
    )
    scene.add(camera, pose=cam.camera_to_world_gl())
    light = pyrender.DirectionalLight(color=np.ones(3), intensity=3.0)
    lp = np.eye(4)
    lp[:3, :3] = look_at(np.array([1.5, 4.0, 2.5]), np.zeros(3))[0].T @ np.diag([1, -1, -1])
    scene.add(light, pose=lp)
    fill = pyrender.DirectionalLight(color=np.ones(3), intensity=1.0)
    scene.add(fill, pose=cam.camera_to_world_gl())
    r = pyrender.OffscreenRenderer(cam.width, cam.height)
    try:
        color, _ = r.render(scene)
    finally:
        r.delete()
    return np.ascontiguousarray(color[:, :, :3])


def _add_figure(scene, pyrender, ch: Character, P, R, wood) -> None:
    import trimesh

    from core.body.proportions import proportions_of

    scale = proportions_of(ch).bone_multipliers(ch)
    for j, jt in enumerate(ch.joints):
        a = P[j]
        b = a + R[j] @ jt.bone
        length = float(np.linalg.norm(b - a))
        r = _radius(jt.name) * (scale[j] if jt.name == "head" else math.sqrt(scale[j]))
        if jt.name == "head":
            m = trimesh.creation.icosphere(subdivisions=3, radius=r)
            m.apply_scale((1.0, 1.25, 1.05))
            m.apply_translation(0.5 * (a + b))
        elif length < 1e-4:
            continue
        else:
            m = trimesh.creation.capsule(height=length, radius=r, count=(12, 12))
            m.apply_transform(_segment(a, b))
        scene.add(pyrender.Mesh.from_trimesh(m, material=wood, smooth=True))


def _add_face(scene, pyrender, ch: Character, P, R, wood) -> None:
    import trimesh

    j = ch.joint_index("head")
    centre = P[j] + R[j] @ (0.5 * ch.joints[j].bone)
    dark = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=(0.05, 0.04, 0.03, 1.0), metallicFactor=0.0, roughnessFactor=0.5
    )
    # the head's front is +z of its frame at rest (the character faces +z)
    parts = [((0.0, -0.01, 0.105), 0.022, wood)]
    parts += [((sx, 0.03, 0.092), 0.014, dark) for sx in (-0.035, 0.035)]
    for off, r, mat in parts:
        m = trimesh.creation.icosphere(subdivisions=2, radius=r)
        m.apply_translation(centre + R[j] @ np.array(off))
        scene.add(pyrender.Mesh.from_trimesh(m, material=mat, smooth=True))


def _segment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A transform taking trimesh's capsule (centred, along z) onto the segment a-b."""
    d = b - a
    z = d / np.linalg.norm(d)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = 0.5 * (a + b)
    return T


def render_cases(data: str, preset: str, folder: str, n: int = 20, seed: int = 0) -> list[Path]:
    """The rendered truth of ``posetrace eval --proportions`` for one preset: one image
    and one sidecar JSON per case (the true pose, proportions and camera)."""
    import cv2

    from core.data.dataset import PoseDatabase
    from core.evaluation.proportions import cases

    ch = default_character()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for k, case in enumerate(cases(PoseDatabase.load(data), ch, preset, n, seed)):
        img = render_mannequin(case.figure(ch), case.x, case.camera)
        f = out / f"{preset}_{k:02d}.jpg"
        if not cv2.imwrite(str(f), img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90]):
            raise SystemExit(f"{f}: cannot write the image")
        side = {
            "what": f"a {preset} mannequin in a held-out motion-capture pose "
            "(app/render/sample_photo.py, the cases of posetrace eval --proportions)",
            "seed": seed,
            "case": k,
            **case.to_dict(),
        }
        f.with_suffix(".json").write_text(json.dumps(side, indent=1) + "\n")
        written.append(f)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="pose database .npz (posetrace data build)")
    ap.add_argument(
        "-o",
        "--output",
        required=True,
        help="image to write (.jpg or .png); a folder with --proportions",
    )
    ap.add_argument(
        "--proportions",
        choices=["adult", "child", "heroic", "chibi"],
        help="render the rendered-truth cases of this preset (posetrace eval --proportions)",
    )
    ap.add_argument("--n", type=int, default=20, help="cases with --proportions (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="cases' seed with --proportions")
    ap.add_argument("--index", type=int, help="pose index in the database (default: chosen)")
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=1280)
    ap.add_argument("--azimuth", type=float, default=30.0, help="degrees off the figure's front")
    ap.add_argument("--elevation", type=float, default=8.0)
    args = ap.parse_args(argv)
    if args.proportions:
        files = render_cases(args.data, args.proportions, args.output, args.n, args.seed)
        print(f"{args.output}: {len(files)} {args.proportions} renders with sidecars")
        return 0

    import cv2

    from core.data.dataset import PoseDatabase, train_test_split

    ch = default_character()
    db = PoseDatabase.load(args.data)
    Xall = db.pose_vectors
    _, test = train_test_split(db)
    if args.index is None:
        # an expressive pose: a kick (one ankle high) with the hands apart
        X = Xall[test]
        P = K.forward_batch(ch, X)
        j = {n: ch.joint_index(n) for n in ("lfoot", "rfoot", "lhand", "rhand", "head")}
        kick = np.abs(P[:, j["lfoot"], 1] - P[:, j["rfoot"], 1])
        hands = np.linalg.norm(P[:, j["lhand"]] - P[:, j["rhand"]], axis=1)
        upright = P[:, j["head"], 1] - P[:, 0, 1] > 0.45
        score = np.where(upright, kick + 0.5 * hands, -np.inf)
        idx = int(test[int(np.argmax(score))])
    else:
        idx = args.index
    x = Xall[idx].copy()
    x[[0, 2]] = 0.0  # the figure at the origin
    P = K.joint_positions(ch, x)
    # azimuth relative to where the figure faces (the pelvis' forward axis, +z at rest)
    from core.geometry.rotations import rotvec_to_matrix

    fwd = rotvec_to_matrix(x[3:6]) @ np.array([0.0, 0.0, 1.0])
    heading = math.degrees(math.atan2(fwd[0], fwd[2]))
    cam = photo_camera(P, args.width, args.height, heading + args.azimuth, args.elevation)
    img = render_mannequin(ch, x, cam)
    out = Path(args.output)
    ok = cv2.imwrite(str(out), img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 88])
    if not ok:
        raise SystemExit(f"{out}: cannot write the image")
    side = {
        "what": "a held-out motion-capture pose rendered as a wooden mannequin (app/render/sample_photo.py)",
        "pose_index": idx,
        "subject": str(db.subjects[idx]),
        "pose": [float(v) for v in x],
        "camera": cam.to_dict(),
    }
    out.with_suffix(".json").write_text(json.dumps(side, indent=1) + "\n")
    print(f"{out}: pose {idx} of subject {side['subject']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
