"""The 3D view's figure: an artist's mannequin built once per character.

Every limb bone is a capsule (the thickness an artist's wooden mannequin has, the same
table and rule as the sample photo's mannequin, ``app/render/sample_photo.py``), the
moving joints are balls a little wider than the limbs, the head an ellipsoid. The trunk
is one smooth body (:func:`_trunk`): elliptical rings along the spine from the hips to
the shoulders, each ring bound to the spine joints around it with blended weights, so
it bends at the lower back, the upper back and the chest without a seam. (Three
capsules of nearly equal radii, one per spine bone, overlapped almost tangentially and
drew jagged, flickering seams across the chest and belly.) Left parts are tinted red,
right parts blue (the photo overlay's colours), the trunk and head a neutral grey.

The mesh is made once, in the rest pose, where every joint frame is the world's
(:mod:`core.body.skeleton`); a limb's vertex belongs to one joint (rigid skinning), a
trunk vertex to at most two (``p = (1 - w) (P_a + W_a q_a) + w (P_b + W_b q_b)``), with
``(P, W)`` from :func:`core.body.kinematics.world_transforms`. That keeps the whole
figure one vertex buffer and one draw call, whatever the pose (pyrender's per-draw
overhead, in Python, is what a frame costs on software OpenGL; see
:mod:`app.render.render3d`). The head's vertices come last (:attr:`Mannequin.head`), so
a renderer can draw it see-through over the body behind it in the same draw.

Geometry comes from the :class:`~core.body.skeleton.Character` given (a scaled
character gets its own bone lengths): each capsule's radius is the standard
character's times ``sqrt(s)``, ``s`` the bone's length over the standard's, the head's
times ``s`` (:func:`thickness_scales`; the sample photo's rule, so the figure in the 3D
view and over the photo is the figurine the photo shows: a chibi's short limbs are
stubby, 0.67 of an adult's radius on 0.45 of its length, not sticks). The trunk's
width follows the figure's own shoulders and hips, its depth the torso's scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.body.skeleton import Character

#: Capsule radius (metres) by the end of a CMU bone name, for the default character.
#: ``hipjoint`` and the spine bones are drawn by the trunk; their radii are the
#: thickness there (the femur balls and highlights use them).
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
HEAD_SUBDIVISIONS = 3  # icosphere: 1280 triangles (seen through, a smooth outline)
#: The balls at the joints, by the end of a CMU joint name: ball radius over the
#: largest capsule radius meeting there.
BALLS: dict[str, float] = {
    "femur": 1.15,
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

#: The spine joints the trunk is bound to, from the pelvis up, and the joint at the
#: neck's base (where the trunk's top is measured to).
SPINE = ("root", "lowerback", "upperback", "thorax")
NECK_BASE = "lowerneck"
#: The standard adult's trunk: (height above the root, half-width, half-depth, forward
#: offset of the ring's centre), metres. Heights 0, 0.117, 0.233 and 0.35 are the
#: lower back, upper back, chest and neck base joints; the hip joints are at -0.10.
TRUNK_PROFILE = np.array(
    [
        (-0.180, 0.000, 0.000, 0.000),
        (-0.172, 0.060, 0.050, -0.005),
        (-0.150, 0.118, 0.085, -0.008),
        (-0.115, 0.150, 0.100, -0.010),
        (-0.070, 0.160, 0.104, -0.010),
        (-0.020, 0.154, 0.100, -0.006),
        (0.040, 0.138, 0.092, 0.000),
        (0.095, 0.128, 0.088, 0.006),
        (0.155, 0.136, 0.096, 0.012),
        (0.225, 0.153, 0.106, 0.016),
        (0.295, 0.163, 0.108, 0.016),
        (0.350, 0.160, 0.100, 0.010),
        (0.395, 0.140, 0.084, 0.002),
        (0.425, 0.095, 0.062, 0.000),
        (0.442, 0.040, 0.030, 0.000),
        (0.446, 0.000, 0.000, 0.000),
    ]
)
TRUNK_RINGS = 34  # rings from the bottom to the top, poles included
TRUNK_SECTIONS = 24  # vertices around a ring
#: A spine joint's bend is spread over this far (standard metres) either side of it.
TRUNK_BLEND = 0.04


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
    The trunk's vertices ``blend`` also follow ``joint2`` (offsets ``offsets2``) with
    weight ``weight2``. ``head`` is the head's vertices (the last ones) and
    ``head_faces`` its faces (the last ones). ``thickness[j]`` is the radius of the
    widest part at joint j (for highlights)."""

    joint: np.ndarray  # (V,) int
    offsets: np.ndarray  # (V, 3)
    normals: np.ndarray  # (V, 3)
    colours: np.ndarray  # (V, 4)
    faces: np.ndarray  # (F, 3) int
    thickness: np.ndarray  # (J,)
    blend: np.ndarray  # (B,) int: vertices bound to two joints
    joint2: np.ndarray  # (B,) int
    offsets2: np.ndarray  # (B, 3)
    weight2: np.ndarray  # (B,)
    head: slice
    head_faces: slice

    @classmethod
    def build(cls, ch: Character) -> Mannequin:
        import trimesh

        from core.body import kinematics as K

        P0 = K.joint_positions(ch, _rest(ch))
        scales = thickness_scales(ch)
        trunk = _trunk(ch, P0)
        # the spine bones and the pelvis's are the trunk's (a capsule each without it)
        drawn_by_trunk = (
            (set(SPINE[1:]) | {"lhipjoint", "rhipjoint"}) if trunk is not None else set()
        )
        parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, tuple]] = []
        head_part = None
        thick = np.zeros(ch.n_joints)
        radius = np.zeros(ch.n_joints)
        for j, jt in enumerate(ch.joints):
            length = float(np.linalg.norm(jt.bone))
            if jt.name == "head":
                r = HEAD_RADIUS * scales[j]
                m = trimesh.creation.icosphere(subdivisions=HEAD_SUBDIVISIONS, radius=1.0)
                m.apply_scale(r * HEAD_AXES)
                m.apply_translation(P0[j] + 0.5 * jt.bone)
                thick[j] = r * HEAD_AXES.max()
                head_part = (j, m.vertices, m.vertex_normals, m.faces, _colour("centre"))
                continue
            r = _lookup(RADIUS, jt.name)
            if r is None:
                continue
            r *= scales[j]
            thick[j] = max(thick[j], r)
            if jt.name in drawn_by_trunk or length < 1e-6:
                continue
            radius[j] = r
            m = trimesh.creation.capsule(height=length, radius=r, count=CAPSULE_COUNT)
            z0 = m.vertices[:, 2].min() + r  # trimesh centres its capsule; start at z = 0
            m.apply_translation((0.0, 0.0, -z0))
            m.apply_transform(_onto(P0[j], jt.bone))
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
        n_rigid = sum(len(p[1]) for p in parts)
        if trunk is not None:
            V, N, F, ja, jb, w, widths = trunk
            parts.append((-1, V, N, F, _colour("centre")))
            for name, width in widths.items():
                thick[ch.index[name]] = max(thick[ch.index[name]], width)
        if head_part is not None:
            parts.append(head_part)
        joint, offs, norms, cols, faces = [], [], [], [], []
        n = 0
        for j, V, N, F, c in parts:
            if j < 0:  # the trunk: bound to ja (and jb)
                joint.append(ja)
                offs.append(np.asarray(V) - P0[ja])
            else:
                joint.append(np.full(len(V), j))
                offs.append(np.asarray(V) - P0[j])
            norms.append(np.asarray(N))
            cols.append(np.tile(c, (len(V), 1)))
            faces.append(np.asarray(F) + n)
            n += len(V)
        faces_all = np.concatenate(faces).astype(np.int64)
        if trunk is not None:
            V, _, _, ja, jb, w, _ = trunk
            moving = np.flatnonzero(w > 0)
            blend = n_rigid + moving
            joint2 = jb[moving]
            offsets2 = V[moving] - P0[joint2]
            weight2 = w[moving]
        else:
            blend = joint2 = np.zeros(0, np.int64)
            offsets2, weight2 = np.zeros((0, 3)), np.zeros(0)
        n_head = len(head_part[1]) if head_part is not None else 0
        n_head_faces = len(head_part[3]) if head_part is not None else 0
        return cls(
            joint=np.concatenate(joint).astype(np.int64),
            offsets=np.concatenate(offs),
            normals=np.concatenate(norms),
            colours=np.concatenate(cols),
            faces=faces_all,
            thickness=thick,
            blend=np.asarray(blend, np.int64),
            joint2=np.asarray(joint2, np.int64),
            offsets2=np.asarray(offsets2, float),
            weight2=np.asarray(weight2, float),
            head=slice(n - n_head, n),
            head_faces=slice(len(faces_all) - n_head_faces, len(faces_all)),
        )

    def vertices(self, P: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions and normals (V, 3) for joint positions ``P`` (J, 3) and
        world rotations ``W`` (J, 3, 3)."""
        Wv = W[self.joint]
        pos = P[self.joint] + np.einsum("vab,vb->va", Wv, self.offsets)
        nrm = np.einsum("vab,vb->va", Wv, self.normals)
        if len(self.blend):
            b, w = self.blend, self.weight2[:, None]
            W2 = W[self.joint2]
            pos2 = P[self.joint2] + np.einsum("vab,vb->va", W2, self.offsets2)
            nrm2 = np.einsum("vab,vb->va", W2, self.normals[b])
            pos[b] = (1.0 - w) * pos[b] + w * pos2
            mixed = (1.0 - w) * nrm[b] + w * nrm2
            nrm[b] = mixed / np.maximum(np.linalg.norm(mixed, axis=1, keepdims=True), 1e-9)
        return pos, nrm


def thickness_scales(ch: Character) -> np.ndarray:
    """Per joint: how much thicker than the standard character's (1 for it): the
    square root of the bone's length ratio, the head's ratio itself (the sample photo's
    rule: a figurine's limbs are stubby, a child's a little slimmer than an adult's)."""
    from core.body.proportions import standard_of

    ref = standard_of(ch)
    out = np.ones(ch.n_joints)
    if ch is ref:
        return out
    for j, jt in enumerate(ch.joints):
        k = ref.index.get(jt.name)
        if k is None:
            continue
        L0 = float(np.linalg.norm(ref.joints[k].bone))
        L = float(np.linalg.norm(jt.bone))
        if L0 > 1e-9 and L > 1e-9:
            out[j] = L / L0 if jt.name == "head" else np.sqrt(L / L0)
    return out


def _trunk(ch: Character, P0: np.ndarray):
    """The trunk's rest mesh bound to the spine, or None for a skeleton without the
    CMU spine: (vertices, normals, faces, joint a, joint b, weight of b, {joint name:
    half-width there}).

    The standard adult's profile (:data:`TRUNK_PROFILE`) is laid along this figure's
    own spine (its joints at rest), the pelvis below the root along the hip joints'
    drop; widths follow the figure's hips (below the waist) and shoulders (the chest),
    depths the square root of the torso's and pelvis's length scales."""
    from scipy.interpolate import PchipInterpolator

    from core.body.proportions import standard_of

    names = (*SPINE, NECK_BASE, "lhipjoint", "rhipjoint", "lclavicle", "rclavicle")
    if not all(n in ch.index for n in names):
        return None
    ref = standard_of(ch)
    # the spine from the lower back's pivot (the root's place) up to the neck's base
    poly = (*SPINE[1:], NECK_BASE)
    spine = P0[[ch.index[n] for n in poly]]
    R0 = _rest_positions(ref)[[ref.index[n] for n in poly]]
    std_h = R0[:, 1] - R0[0, 1]  # the standard's: 0, 0.117, 0.233, 0.35

    def ratio(name: str, axis: int | None = None) -> float:
        a = ch.joints[ch.index[name]].bone
        b = ref.joints[ref.index[name]].bone
        if axis is not None:
            a, b = abs(a[axis]), abs(b[axis])
        else:
            a, b = np.linalg.norm(a), np.linalg.norm(b)
        return float(a / b) if b > 1e-9 else 1.0

    hips = 0.5 * (ratio("lhipjoint", 0) + ratio("rhipjoint", 0))
    drop = 0.5 * (ratio("lhipjoint", 1) + ratio("rhipjoint", 1))
    shoulders = 0.5 * (ratio("lclavicle", 0) + ratio("rclavicle", 0))
    torso = float(np.linalg.norm(np.diff(spine, axis=0), axis=1).sum() / max(std_h[-1], 1e-9))
    prof = TRUNK_PROFILE
    hs = np.linspace(prof[0, 0], prof[-1, 0], TRUNK_RINGS)
    a_std, b_std, dz_std = (PchipInterpolator(prof[:, 0], prof[:, k])(hs) for k in (1, 2, 3))

    # a ring's centre: on the figure's spine at the standard height's place along it
    # (above the neck's base: on along the last bone), the pelvis straight down
    centre = np.zeros((len(hs), 3))
    for i, h in enumerate(hs):
        if h <= 0.0:
            centre[i] = spine[0] + (0.0, h * drop, 0.0)
            continue
        k = min(int(np.searchsorted(std_h, h, side="right")) - 1, len(std_h) - 2)
        t = (h - std_h[k]) / (std_h[k + 1] - std_h[k])
        centre[i] = spine[k] + t * (spine[k + 1] - spine[k])
    # widths: the hips' below the waist, the shoulders' on the chest, blended between;
    # depths: the square root of the length scale (as the capsules' radii)
    up = np.clip((hs - 0.02) / (std_h[2] - 0.02), 0.0, 1.0)
    a = np.maximum(a_std * (hips + (shoulders - hips) * up), 0.0)
    depth_scale = np.sqrt(np.where(hs < 0.0, drop, torso))
    b = np.maximum(b_std * depth_scale, 0.0)
    centre[:, 2] += dz_std * depth_scale

    # the joints: the root below the lower back's pivot, each spine bone above its own
    # pivot; blended across each pivot over +-TRUNK_BLEND (smoothstep)
    joints = np.array([ch.index[n] for n in SPINE])
    pivots = std_h[:3]  # root | lowerback, lowerback | upperback, upperback | thorax
    ja = joints[np.searchsorted(pivots, hs, side="right")]
    jb = ja.copy()
    w = np.zeros(len(hs))
    for i, pivot in enumerate(pivots):
        s = (hs - (pivot - TRUNK_BLEND)) / (2.0 * TRUNK_BLEND)
        near = (s > 0.0) & (s < 1.0)
        ja[near], jb[near] = joints[i], joints[i + 1]
        w[near] = s[near] * s[near] * (3.0 - 2.0 * s[near])

    # rings of TRUNK_SECTIONS vertices; the first and last rings are poles
    ang = np.linspace(0.0, 2.0 * np.pi, TRUNK_SECTIONS, endpoint=False)
    ring = np.stack([np.cos(ang), np.zeros_like(ang), np.sin(ang)], axis=1)
    V, ring_of = [centre[0]], [0]
    for i in range(1, len(hs) - 1):
        V.extend(centre[i] + ring * (a[i], 0.0, b[i]))
        ring_of.extend([i] * TRUNK_SECTIONS)
    V.append(centre[-1])
    ring_of.append(len(hs) - 1)
    V, ring_of = np.array(V), np.array(ring_of)
    F = []
    n = TRUNK_SECTIONS
    for s in range(n):  # bottom fan: faces point outward (down)
        F.append((0, 1 + (s + 1) % n, 1 + s))
    for i in range(len(hs) - 3):
        base = 1 + i * n
        for s in range(n):
            p, q = base + s, base + (s + 1) % n
            F.append((p, q, q + n))
            F.append((p, q + n, p + n))
    top, last = len(V) - 1, 1 + (len(hs) - 3) * n
    for s in range(n):
        F.append((last + s, last + (s + 1) % n, top))
    F = np.array(F)
    import trimesh

    mesh = trimesh.Trimesh(V, F, process=False)
    N = np.asarray(mesh.vertex_normals)
    if np.mean(np.einsum("ij,ij->i", N[1:-1], V[1:-1] - centre[ring_of[1:-1]])) < 0:
        F, N = F[:, ::-1], -N  # wound inward: turn it outward
    widths = {}
    at = {
        "root": -0.07,
        "lhipjoint": -0.07,
        "rhipjoint": -0.07,
        "lowerback": 0.06,
        "upperback": 0.17,
        "thorax": 0.29,
    }
    for name, h in at.items():
        i = int(np.argmin(np.abs(hs - h)))
        widths[name] = float(max(a[i], b[i]))
    return V, N, F, ja[ring_of], jb[ring_of], w[ring_of], widths


def _rest_positions(ch: Character) -> np.ndarray:
    """The joints' positions in the rest pose (every joint frame the world's)."""
    from core.body import kinematics as K

    return K.joint_positions(ch, _rest(ch))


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
