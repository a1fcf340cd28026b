"""The 3D view's renderer: the character's pose as a shaded mannequin, offscreen.

The view re-renders while the user drags, so nothing is rebuilt per frame. The
figure is one mesh (:class:`app.render.mannequin.Mannequin`: capsules per bone, balls at
the joints, an ellipsoid head, left / right tinted) whose vertex buffer is rewritten
in place each frame (one draw call, rigid skinning in numpy); the extras (ghost
poses as thin sticks, highlighted body points, 3D targets) are unit meshes drawn
*instanced*, a frame only rewriting their instance matrices. pyrender binds the
shader and sets every light's uniforms per draw, in Python: on software Mesa
(llvmpipe, 2 cores) the number of draws, not the pixels, is what a small frame
costs, so a frame is three or four draws whatever the pose. 4x multisampling costs
about 2.5x (see :attr:`SkeletonRenderer.antialias`), and a filled floor plane cost
more than the figure, hence a floor of grid lines only.

Geometry comes from :mod:`core.body.kinematics` (no math here) and from the character
given (a scaled character gets its own bone lengths and thicknesses).

Pixels agree with :class:`core.geometry.camera.PinholeCamera`: the pyrender camera is an
``IntrinsicsCamera`` built from ``camera.gl_intrinsics()`` and posed by
``camera_to_world_gl()``, so a joint projected by ``camera.project`` is where it is
drawn. :meth:`SkeletonRenderer.render` takes the 3D view's :class:`OrbitCamera` or
any :class:`PinholeCamera` (the photo's: the view through the photo camera), at the
renderer's size (a photo camera is :meth:`~core.geometry.camera.PinholeCamera.scaled` to it),
optionally with a transparent background (RGBA) to lay over the photo.

The GL context belongs to the thread that first renders; use one renderer from
one thread. On Linux with no ``PYOPENGL_PLATFORM`` set, EGL is chosen (headless,
works with Mesa's software renderer) before pyrender is first imported.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from app.render.mannequin import HEAD_AXES, SIDE_COLOURS, Mannequin, side_of
from app.render.mannequin import HEAD_RADIUS as _HEAD_MANNEQUIN
from app.render.pyrender_adapter import (
    delete_offscreen,
    release_current,
    render_with_samples,
    reset_framebuffers,
    upload_instances,
    upload_vertices,
)
from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.camera import OrbitCamera, PinholeCamera

#: Colours as displayed (sRGB, 0..1, and alpha). Left / right as in the photo overlay.
COLOURS: dict[str, tuple[float, float, float, float]] = {
    "left": (*SIDE_COLOURS["left"], 1.0),
    "right": (*SIDE_COLOURS["right"], 1.0),
    "centre": (*SIDE_COLOURS["centre"], 1.0),
    "highlight": (1.0, 0.78, 0.05, 1.0),
    "ghost": (0.55, 0.6, 0.7, 0.45),
    "target": (0.85, 0.1, 0.75, 1.0),
    "grid": (0.62, 0.62, 0.6, 1.0),
}
BACKGROUND = (0.93, 0.93, 0.92)

#: The 3D view's and the thumbnails' head opacity where it faces the eye (its rim is
#: opaque, :func:`head_opacity`): the body behind a big head shows through. The view
#: through the photo camera keeps the head solid, as the photo shows it.
VIEW_HEAD_ALPHA = 0.3
FIGURE_ALPHA = 0.999  # the opaque parts: 0.1% of what is behind, under a grey level

BONE_RADIUS = 0.022  # ghosts: thin sticks
JOINT_RADIUS = 0.032
HEAD_RADIUS = 0.095
HIGHLIGHT_RADIUS = 0.05  # at least; wider where the figure is thicker
TARGET_RADIUS = 0.025
GRID_CELL = 0.5  # metres
GRID_CELLS = 8  # per side: a 4 m x 4 m grid

CYLINDER_SECTIONS = 10

__all__ = ["BACKGROUND", "COLOURS", "VIEW_HEAD_ALPHA", "SkeletonRenderer", "side_of"]


def _bone_matrices(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """(n,4,4) instance matrices taking the unit cylinder (radius 1, z in [0, 1]) onto
    the segments a -> b."""
    d = b - a
    length = np.linalg.norm(d, axis=1, keepdims=True)
    z = d / np.maximum(length, 1e-12)
    helper = np.where(np.abs(z[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    M = np.zeros((len(a), 4, 4))
    M[:, :3, 0] = x * radius
    M[:, :3, 1] = y * radius
    M[:, :3, 2] = d
    M[:, :3, 3] = a
    M[:, 3, 3] = 1.0
    return M


def _sphere_matrices(p: np.ndarray, radius: np.ndarray | float) -> np.ndarray:
    """(n,4,4) instance matrices taking the unit sphere onto spheres at p."""
    M = np.zeros((len(p), 4, 4))
    r = np.broadcast_to(np.asarray(radius, dtype=float), (len(p),))
    M[:, 0, 0] = M[:, 1, 1] = M[:, 2, 2] = r
    M[:, :3, 3] = p
    M[:, 3, 3] = 1.0
    return M


class SkeletonRenderer:
    """Offscreen pyrender renderer of the character's pose (the 3D view, the view
    through the photo camera, the alternatives' thumbnails).

    Construction is cheap; the GL context, the meshes and the scene are made on
    the first :meth:`render` (which raises :class:`RuntimeError` when no OpenGL
    context can be created, so the caller can fall back).
    """

    def __init__(
        self, ch: Character, width: int = 640, height: int = 480, *, antialias: bool = True
    ):
        self._antialias = bool(antialias)
        self.width, self.height = self._size(width, height)
        self._renderer: Any = None
        self._scene: Any = None
        self.set_character(ch)

    def set_character(self, ch: Character) -> None:
        """Draw another character from the next render on (e.g. the photo's fitted
        proportions). Same joints, other lengths (the usual case) keep the scene and
        the GL context: only the figure's vertices change, and they are rewritten every
        frame anyway; another skeleton rebuilds the scene."""
        if getattr(self, "ch", None) is ch:
            return
        self.ch = ch
        names = ch.names
        self._all_bones = np.array(
            [j for j, jt in enumerate(ch.joints) if np.linalg.norm(jt.bone) > 1e-9], int
        )
        # One ghost sphere per distinct joint position (root and hip joints coincide,
        # so do the neck base and the clavicles).
        P0 = K.joint_positions(ch, ch.rest_pose())
        keep: list[int] = []
        for j in range(ch.n_joints):
            if not any(np.linalg.norm(P0[j] - P0[k]) < 1e-6 for k in keep):
                keep.append(j)
        self._all_spheres = np.array(keep, int)
        self._head_point = K.compile_points(ch, ["head.mid"]) if "head" in ch.index else None
        self._bone_vectors = np.array([jt.bone for jt in ch.joints], dtype=float)
        radius = np.full(ch.n_joints, JOINT_RADIUS)
        for j in range(ch.n_joints):  # small end joints as thin as the bones
            if not ch.children(j) or names[j].endswith(("hand", "wrist")):
                radius[j] = BONE_RADIUS * 1.1
        self._ghost_radii = radius[self._all_spheres]
        old = getattr(self, "mannequin", None)
        self.mannequin = Mannequin.build(ch)
        self._ghost_head = HEAD_RADIUS * (
            self.mannequin.thickness[ch.index["head"]] / (HEAD_AXES.max() * _HEAD_MANNEQUIN)
            if "head" in ch.index
            else 1.0
        )
        self._highlight_cache: dict[tuple[str, ...], tuple[K.PointSet, np.ndarray]] = {}
        same_mesh = (
            old is not None
            and len(old.offsets) == len(self.mannequin.offsets)
            and np.array_equal(old.faces, self.mannequin.faces)
        )
        if not same_mesh:
            self._scene = None  # rebuilt with the new figure on the next render

    # ------------------------------------------------------------------ public
    def resize(self, width: int, height: int) -> None:
        """Set the image size of the next renders."""
        self.width, self.height = self._size(width, height)
        if self._renderer is not None:
            self._renderer.viewport_width = self.width
            self._renderer.viewport_height = self.height

    @property
    def has_context(self) -> bool:
        """Whether its OpenGL context exists (the first frame creates it, which costs a
        few frames' time)."""
        return self._renderer is not None

    @property
    def antialias(self) -> bool:
        """4x multisampling. On software Mesa it costs about 2.5x the frame time, so the
        view may switch it off while the user drags and back on when they let go."""
        return self._antialias

    @antialias.setter
    def antialias(self, on: bool) -> None:
        on = bool(on)
        if on != self._antialias and self._renderer is not None:
            reset_framebuffers(self._renderer)
        self._antialias = on

    def render(
        self,
        x: np.ndarray,
        camera: OrbitCamera | PinholeCamera,
        *,
        ghosts: Sequence[np.ndarray] = (),
        highlight: Sequence[str] = (),
        targets3d: np.ndarray | None = None,
        floor: float | None = None,
        show_floor: bool = True,
        rgba: bool = False,
        head_alpha: float = 1.0,
    ) -> np.ndarray:
        """The pose ``x`` seen through ``camera``: an (H, W, 3) uint8 RGB image, or
        (H, W, 4) RGBA with a transparent background when ``rgba``.

        ``camera``: the 3D view's orbit camera, or a photo's pinhole camera (scaled to
        this renderer's size, so the image lies on the photo pixel edge on pixel edge).
        ``ghosts``: other poses drawn as translucent sticks; ``highlight``: body points
        (joint names, landmarks such as ``left_knee``, ``joint.mid``) drawn as balls in
        the accent colour, wider than the figure there; ``targets3d``: (N,3) points
        drawn as small markers; ``floor``: the grid's height (default: under the
        figure's lowest point); ``show_floor``: draw the grid at all; ``head_alpha``:
        the head's opacity where it faces the eye (1: solid; less: the body behind it
        shows through, and the head's rim stays opaque so its outline reads, see
        :func:`head_opacity`).
        Raises ValueError for a pose of the wrong length or with NaN / infinity.
        """
        x = self._check_pose(x, "pose x")
        ghosts = [self._check_pose(g, f"ghosts[{i}]") for i, g in enumerate(ghosts)]
        hl = self._highlight_points(highlight)
        targets = self._check_targets(targets3d)
        if floor is not None and not np.isfinite(floor):
            raise ValueError(f"floor: must be a finite height, got {floor!r}")
        if not (isinstance(head_alpha, (int, float)) and 0.0 <= head_alpha <= 1.0):
            raise ValueError(f"head_alpha: must be a number in [0, 1], got {head_alpha!r}")
        cam = self._camera_for(camera)
        self._ensure_scene()
        try:
            self._update_scene(x, cam, ghosts, hl, targets, floor, show_floor, head_alpha)
            self._scene.bg_color = (*BACKGROUND, 0.0 if rgba else 1.0)
            color, _ = self._draw(rgba)
        except Exception as e:  # a lost context, a driver error: say what failed
            raise RuntimeError(f"3D view: OpenGL rendering failed ({type(e).__name__}: {e})") from e
        finally:
            release_current(self._renderer)
        return np.ascontiguousarray(color if rgba else color[:, :, :3])

    def _camera_for(self, camera: OrbitCamera | PinholeCamera) -> PinholeCamera:
        if isinstance(camera, OrbitCamera):
            return camera.camera(self.width, self.height)
        if isinstance(camera, PinholeCamera):
            if (camera.width, camera.height) == (self.width, self.height):
                return camera
            return camera.scaled(self.width, self.height)
        raise ValueError(f"camera: expected an OrbitCamera or a PinholeCamera, got {camera!r}")

    def _update_scene(
        self,
        x: np.ndarray,
        cam: PinholeCamera,
        ghosts: list[np.ndarray],
        hl: tuple[K.PointSet, np.ndarray] | None,
        targets: np.ndarray | None,
        floor: float | None,
        show_floor: bool,
        head_alpha: float = 1.0,
    ) -> None:
        """The figure's vertices, instance matrices of the extras, the floor, the camera."""
        P, W = K.world_transforms(self.ch, x)
        m = self.mannequin
        pos, nrm = m.vertices(P, W)
        self._vertex_data[:, 0:3] = pos
        self._vertex_data[:, 3:6] = nrm
        head = m.head
        self._vertex_data[head, 9] = (
            1.0 if head_alpha >= 1.0 else head_opacity(pos[head], nrm[head], cam, head_alpha)
        )
        upload_vertices(self._renderer, self._figure_prim, self._vertex_data)

        gb, gs = [], []
        for g in ghosts:
            Pg, Wg = K.world_transforms(self.ch, g)
            eg = Pg + np.einsum("jik,jk->ji", Wg, self._bone_vectors)
            b = self._all_bones
            gb.append(_bone_matrices(Pg[b], eg[b], BONE_RADIUS))
            s = self._all_spheres
            gs.append(_sphere_matrices(Pg[s], self._ghost_radii))
            if self._head_point is not None:
                gs.append(
                    _sphere_matrices(
                        K.point_positions(self.ch, g, self._head_point), self._ghost_head
                    )
                )
        self._set("bone.ghost", np.concatenate(gb) if gb else None)
        self._set("joint.ghost", np.concatenate(gs) if gs else None)

        if hl is not None:
            pts, radii = hl
            self._set("highlight", _sphere_matrices(K.point_positions(self.ch, x, pts), radii))
        else:
            self._set("highlight", None)
        self._set("target", None if targets is None else _sphere_matrices(targets, TARGET_RADIUS))

        self._floor_mesh_node.mesh.is_visible = bool(show_floor)
        if show_floor:
            if floor is None:
                floor = float(pos[:, 1].min())
            cx = GRID_CELL * np.round(P[0, 0] / GRID_CELL)
            cz = GRID_CELL * np.round(P[0, 2] / GRID_CELL)
            floor_pose = np.eye(4)
            floor_pose[:3, 3] = (cx, floor, cz)
            self._scene.set_pose(self._floor_mesh_node, floor_pose)

        for key, value in cam.gl_intrinsics().items():  # fx, fy, cx, cy, znear, zfar
            setattr(self._camera, key, value)
        self._scene.set_pose(self._camera_node, cam.camera_to_world_gl())

    def _draw(self, rgba: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """pyrender's render, with the multisample count this renderer wants (4x, or
        none while :attr:`antialias` is off): :func:`render_with_samples`."""
        import pyrender

        flags = pyrender.RenderFlags.RGBA if rgba else pyrender.RenderFlags.NONE
        return render_with_samples(self._renderer, self._scene, 4 if self._antialias else 0, flags)

    def close(self) -> None:
        """Release the GL context (safe to call twice; a later render makes a new one)."""
        r, self._renderer = self._renderer, None
        if r is not None:
            try:
                delete_offscreen(r)
            except Exception:  # the context may already be gone; nothing left to free
                pass

    def __del__(self) -> None:  # best effort: a renderer dropped without close()
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ checks
    @staticmethod
    def _size(width: int, height: int) -> tuple[int, int]:
        w, h = int(width), int(height)
        if w != width or h != height or w < 1 or h < 1:
            raise ValueError(
                f"image size: width and height must be positive integers, got {width}x{height}"
            )
        return w, h

    def _check_pose(self, x: Any, what: str) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.ch.n_pose,):
            raise ValueError(
                f"{what}: pose vector must have shape ({self.ch.n_pose},) (6 + D), got {x.shape}"
            )
        bad = np.flatnonzero(~np.isfinite(x))
        if len(bad):
            raise ValueError(f"{what}: contains NaN or infinity at index {int(bad[0])}")
        return x

    def _check_targets(self, t: Any) -> np.ndarray | None:
        if t is None:
            return None
        t = np.asarray(t, dtype=float)
        if t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"targets3d: expected shape (N, 3), got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("targets3d: contains NaN or infinity")
        return t if len(t) else None

    def _highlight_points(self, names: Sequence[str]) -> tuple[K.PointSet, np.ndarray] | None:
        if isinstance(names, str):
            names = (names,)
        key = tuple(str(n) for n in names)
        if not key:
            return None
        hit = self._highlight_cache.get(key)
        if hit is None:
            try:
                ps = K.compile_points(self.ch, list(key))
            except KeyError as e:
                raise ValueError(f"highlight: {e.args[0] if e.args else e}") from None
            # wider than the figure where the point is, so the accent shows around it
            radii = np.maximum(HIGHLIGHT_RADIUS, 1.3 * self.mannequin.thickness[ps.joints] + 0.01)
            if len(self._highlight_cache) > 64:
                self._highlight_cache.clear()
            hit = self._highlight_cache[key] = (ps, radii)
        return hit

    # ------------------------------------------------------------------ scene
    def _ensure_scene(self) -> None:
        if self._scene is None:
            self._build_scene()
        if self._renderer is None:
            pyrender = import_pyrender()
            try:
                self._renderer = pyrender.OffscreenRenderer(self.width, self.height)
            except Exception as e:
                raise RuntimeError(
                    "3D view: could not create an offscreen OpenGL context "
                    f"(PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM', 'unset')}): "
                    f"{type(e).__name__}: {e}"
                ) from e

    def _build_scene(self) -> None:
        pyrender = import_pyrender()
        import trimesh

        def material(rgba, *, white: bool = False):
            # pyrender shades in linear light and writes colour ** (1 / 2.2): linearise,
            # so a fully lit surface shows the colour as given.
            # the figure blends by its vertices' alpha: all 1 but the head's when it is
            # seen through (its faces last, back faces culled: one layer over the body).
            # An alpha just under 1 puts it in pyrender's transparent pass, after every
            # opaque mesh, so what lies behind the head is drawn before it
            base = (1.0, 1.0, 1.0, FIGURE_ALPHA) if white else (*np.power(rgba[:3], 2.2), rgba[3])
            return pyrender.MetallicRoughnessMaterial(
                baseColorFactor=base,
                metallicFactor=0.0,
                roughnessFactor=0.7,
                alphaMode="BLEND" if base[3] < 1.0 else "OPAQUE",
            )

        scene = pyrender.Scene(bg_color=(*BACKGROUND, 1.0), ambient_light=(0.3, 0.3, 0.3))
        # the figure: one mesh, vertex colours (linearised like the materials)
        m = self.mannequin
        colours = m.colours.copy()
        colours[:, :3] = np.power(colours[:, :3], 2.2)
        self._vertex_data = np.hstack([m.offsets, m.normals, colours]).astype(np.float32)
        self._figure_prim = pyrender.Primitive(
            positions=m.offsets,
            normals=m.normals,
            color_0=colours,
            indices=m.faces,
            material=material(None, white=True),
        )
        scene.add(pyrender.Mesh([self._figure_prim]))

        # the extras, instanced. Few triangles: on software Mesa the cost per triangle
        # matters at these sizes.
        cyl = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=CYLINDER_SECTIONS)
        cyl.apply_translation((0.0, 0.0, 0.5))
        sph = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        self._prims: dict[str, Any] = {}
        self._meshes: dict[str, Any] = {}
        groups = [("bone.ghost", cyl, "ghost"), ("joint.ghost", sph, "ghost")]
        groups += [("highlight", sph, "highlight"), ("target", sph, "target")]
        for key, geom, colour in groups:
            prim = pyrender.Primitive(
                positions=geom.vertices,
                normals=geom.vertex_normals,
                indices=geom.faces,
                material=material(COLOURS[colour]),
                poses=np.eye(4)[None],
            )
            mesh = pyrender.Mesh([prim], is_visible=False)
            self._prims[key], self._meshes[key] = prim, mesh
            scene.add(mesh)

        self._floor_mesh_node = scene.add(self._floor_mesh(pyrender, material(COLOURS["grid"])))
        self._camera = pyrender.IntrinsicsCamera(fx=500.0, fy=500.0, cx=320.0, cy=240.0)
        self._camera_node = scene.add(self._camera)
        # Key light over the viewer's left shoulder (moves with the camera, so the
        # figure stays readable from every side) and a weak light from straight above.
        key = pyrender.DirectionalLight(color=np.ones(3), intensity=2.0)
        key_pose = np.eye(4)
        key_pose[:3, :3] = _rot_x(np.deg2rad(-35.0)) @ _rot_y(np.deg2rad(-30.0))
        scene.add(key, pose=key_pose, parent_node=self._camera_node)
        top = pyrender.DirectionalLight(color=np.ones(3), intensity=0.8)
        scene.add(top, pose=np.block([[_rot_x(-np.pi / 2), np.zeros((3, 1))], [0, 0, 0, 1]]))
        self._scene = scene

    @staticmethod
    def _floor_mesh(pyrender: Any, material: Any) -> Any:
        """The floor: a grid of GL lines (1 px), centred at 0.

        Lines, not a filled plane or thin quads: a plane shaded over half the image
        cost more than the whole figure on software Mesa.
        """
        half = GRID_CELL * GRID_CELLS / 2.0
        V = []
        for t in np.linspace(-half, half, GRID_CELLS + 1):
            V += [(t, 0.0, -half), (t, 0.0, half), (-half, 0.0, t), (half, 0.0, t)]
        V = np.array(V)
        grid = pyrender.Primitive(
            positions=V,
            normals=np.tile([0.0, 1.0, 0.0], (len(V), 1)),
            material=material,
            mode=pyrender.constants.GLTF.LINES,
        )
        return pyrender.Mesh([grid])

    def _set(self, key: str, M: np.ndarray | None) -> None:
        """Give a group new instance matrices (None or empty: hide it)."""
        mesh, prim = self._meshes[key], self._prims[key]
        if M is None or len(M) == 0:
            mesh.is_visible = False
            return
        mesh.is_visible = True
        prim.poses = M
        upload_instances(self._renderer, prim)


def head_opacity(pos: np.ndarray, nrm: np.ndarray, cam: PinholeCamera, alpha: float) -> np.ndarray:
    """Per head vertex: ``alpha`` where the surface faces the eye, rising to 1 at the
    silhouette, ``alpha + (1 - alpha) (1 - |n . e|)^2`` (``e`` towards the eye): a
    see-through head keeps a solid outline, so its size and place still read."""
    e = cam.center - pos
    e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-9)
    facing = np.abs(np.einsum("ij,ij->i", nrm, e))
    return alpha + (1.0 - alpha) * (1.0 - facing) ** 2


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def import_pyrender() -> Any:
    """pyrender, with EGL chosen on Linux when nothing else was asked for; an import
    failure (no GL library, a broken platform) becomes a RuntimeError that says so."""
    if sys.platform.startswith("linux"):
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    try:
        import pyrender
    except Exception as e:
        raise RuntimeError(
            "3D view: pyrender/OpenGL could not be loaded "
            f"(PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM', 'unset')}): "
            f"{type(e).__name__}: {e}"
        ) from e
    return pyrender
