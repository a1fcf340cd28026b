"""The 3D view's figure: an artist's wooden mannequin built once per character.

Every bone is a capsule (the thickness an artist's mannequin has, the same table as
the sample photo's mannequin, ``app/render/sample_photo.py``), the moving joints are balls a
little wider than the limbs, the head an ellipsoid and the pelvis two thick capsules
from the pelvis to the hips. Left parts are tinted red, right parts blue (the photo
overlay's colours), the trunk and head are a neutral wood grey.

The mesh is made once, in the rest pose, where every joint frame is the world's
(:mod:`core.body.skeleton`); each vertex belongs to one joint (rigid skinning), so a pose
costs one matrix product per vertex: ``p = P_j + W_j q``, ``n = W_j n0`` with
``(P, W)`` from :func:`core.body.kinematics.world_transforms`. That keeps the whole figure
one vertex buffer and one draw call, whatever the pose (pyrender's per-draw overhead,
in Python, is what a frame costs on software OpenGL; see :mod:`app.render.render3d`).

Geometry comes from the :class:`~core.body.skeleton.Character` given (a scaled character
gets its own bone lengths); thicknesses scale with the figure: each radius is the
standard character's (:func:`core.body.proportions.standard_of`) times
``sqrt(s_body * s_bone)`` (``s_body`` the ratio of the
figures' pelvis heights, ``s_bone`` of the bone's own lengths), so a chibi's short
limbs get somewhat thinner and a tall heroic figure broader, and the head follows the
length of its own bone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.body.skeleton import Character

#: Capsule radius (metres) by the end of a CMU bone name, for the default character.
RADIUS: dict[str, float] = {
    "hipjoint": 0.09,
    "femur": 0.065,
    "tibia": 0.048,
    "foot": 0.035,
    "toes": 0.03,
    "lowerback": 0.11,
    "upperback": 0.12,
    "thorax": 0.12,
    "lowerneck": 0.045,
    "upperneck": 0.04,
    "clavicle": 0.04,
    "humerus": 0.042,
    "radius": 0.035,
    "wrist": 0.03,
    "hand": 0.03,
    "fingers": 0.02,
    "thumb": 0.015,
}
#: Head: an ellipsoid on the head bone's middle, half-axes (x, y, z) / head length.
HEAD_AXES = np.array([1.0, 1.25, 1.05])
HEAD_RADIUS = 0.1
#: The balls at the joints, by the end of a CMU joint name: ball radius over the
#: largest capsule radius meeting there.
BALLS: dict[str, float] = {
    "femur": 1.06,
    "tibia": 1.12,
    "foot": 1.2,
    "humerus": 1.15,
    "radius": 1.18,
    "hand": 1.15,
    "lowerneck": 1.1,
}

#: Linear RGB-ish display colours (sRGB, 0..1): the photo overlay's left / right.
SIDE_COLOURS = {
    "left": (230 / 255, 90 / 255, 60 / 255),
    "right": (40 / 255, 120 / 255, 220 / 255),
    "centre": (0.70, 0.66, 0.60),
}
BALL_SHADE = 0.72  # joint balls: a darker shade of their side's colour

CAPSULE_COUNT = (8, 8)  # latitude, longitude sections: ~128 triangles a bone
BALL_SUBDIVISIONS = 1  # icosphere: 80 triangles


def side_of(name: str) -> str:
    """'left', 'right' or 'centre' for a CMU joint name (core.photo.plot's rule)."""
    if name.startswith("l") and not name.startswith("lower"):
        return "left"
    if name.startswith("r") and name != "root":
        return "right"
    return "centre"


def _lookup(table: dict[str, float], name: str) -> float | None:
    for key, value in table.items():
        if name == key or name.endswith(key):
            return value
    return None


@dataclass
class Mannequin:
    """The figure's mesh in joint frames: ``offsets[v]`` (rest-frame vector from joint
    ``joint[v]`` to vertex v), ``normals[v]``, ``colours[v]`` (RGBA), ``faces``.
    ``thickness[j]`` is the radius of the widest part at joint j (for highlights)."""

    joint: np.ndarray  # (V,) int
    offsets: np.ndarray  # (V, 3)
    normals: np.ndarray  # (V, 3)
    colours: np.ndarray  # (V, 4)
    faces: np.ndarray  # (F, 3) int
    thickness: np.ndarray  # (J,)

    @classmethod
    def build(cls, ch: Character) -> Mannequin:
        import trimesh

        from core.body import kinematics as K

        P0 = K.joint_positions(ch, _rest(ch))
        scales = _scales(ch)
        parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, tuple]] = []
        thick = np.zeros(ch.n_joints)
        radius = np.zeros(ch.n_joints)
        for j, jt in enumerate(ch.joints):
            length = float(np.linalg.norm(jt.bone))
            if jt.name == "head":
                r = HEAD_RADIUS * scales[j]
                m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
                m.apply_scale(r * HEAD_AXES)
                m.apply_translation(P0[j] + 0.5 * jt.bone)
                thick[j] = r * HEAD_AXES.max()
                parts.append((j, m.vertices, m.vertex_normals, m.faces, _colour("centre")))
                continue
            r = _lookup(RADIUS, jt.name)
            if r is None or length < 1e-6:
                continue
            r *= scales[j]
            radius[j] = r
            m = trimesh.creation.capsule(height=length, radius=r, count=CAPSULE_COUNT)
            z0 = m.vertices[:, 2].min() + r  # trimesh centres its capsule; start at z = 0
            m.apply_translation((0.0, 0.0, -z0))
            m.apply_transform(_onto(P0[j], jt.bone))
            thick[j] = max(thick[j], r)
            side = "centre" if jt.name.endswith("hipjoint") else side_of(jt.name)  # the pelvis
            parts.append((j, m.vertices, m.vertex_normals, m.faces, _colour(side)))
        for j, jt in enumerate(ch.joints):
            k = _lookup(BALLS, jt.name)
            if k is None:
                continue
            meeting = [radius[j]] + ([radius[jt.parent]] if jt.parent >= 0 else [])
            r = k * max(meeting)
            if r <= 0:
                continue
            m = trimesh.creation.icosphere(subdivisions=BALL_SUBDIVISIONS, radius=r)
            m.apply_translation(P0[j])
            thick[j] = max(thick[j], r)
            rgb = np.array(SIDE_COLOURS[side_of(jt.name)]) * BALL_SHADE
            parts.append((j, m.vertices, m.vertex_normals, m.faces, (*rgb, 1.0)))
        joint, offs, norms, cols, faces = [], [], [], [], []
        n = 0
        for j, V, N, F, c in parts:
            joint.append(np.full(len(V), j))
            offs.append(np.asarray(V) - P0[j])
            norms.append(np.asarray(N))
            cols.append(np.tile(c, (len(V), 1)))
            faces.append(np.asarray(F) + n)
            n += len(V)
        return cls(
            joint=np.concatenate(joint).astype(np.int64),
            offsets=np.concatenate(offs),
            normals=np.concatenate(norms),
            colours=np.concatenate(cols),
            faces=np.concatenate(faces).astype(np.int64),
            thickness=thick,
        )

    def vertices(self, P: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions and normals (V, 3) for joint positions ``P`` (J, 3) and
        world rotations ``W`` (J, 3, 3)."""
        Wv = W[self.joint]
        pos = P[self.joint] + np.einsum("vab,vb->va", Wv, self.offsets)
        nrm = np.einsum("vab,vb->va", Wv, self.normals)
        return pos, nrm


def _colour(side: str) -> tuple[float, float, float, float]:
    return (*SIDE_COLOURS[side], 1.0)


def _rest(ch: Character) -> np.ndarray:
    x = np.zeros(ch.n_pose)
    x[6:] = ch.rest_coordinates()
    return x


def _onto(a: np.ndarray, bone: np.ndarray) -> np.ndarray:
    """4x4 taking +z (from the origin, length |bone|) onto the segment a -> a + bone."""
    z = bone / np.linalg.norm(bone)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = a
    return T


def _scales(ch: Character) -> np.ndarray:
    """Per joint: how much thicker than the standard character's (1 for it)."""
    from core.body.proportions import standard_of

    ref = standard_of(ch)
    if ch is ref:
        return np.ones(ch.n_joints)
    body = ch.rest_height() / max(ref.rest_height(), 1e-9)
    out = np.full(ch.n_joints, body)
    for j, jt in enumerate(ch.joints):
        k = ref.index.get(jt.name)
        if k is None:
            continue
        L0 = float(np.linalg.norm(ref.joints[k].bone))
        L = float(np.linalg.norm(jt.bone))
        if L0 > 1e-9 and L > 1e-9:
            out[j] = np.sqrt(body * L / L0)
    head = ch.index.get("head")
    if head is not None and "head" in ref.index:
        L0 = float(np.linalg.norm(ref.joints[ref.index["head"]].bone))
        L = float(np.linalg.norm(ch.joints[head].bone))
        out[head] = L / L0 if L0 > 1e-9 and L > 1e-9 else body
    return out
