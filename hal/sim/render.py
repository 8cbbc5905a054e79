"""Simulated D415: draws a scene snapshot as aligned colour and depth from the camera above the table.

Why a polygon renderer: perception needs thousands of labelled frames for training and one frame per
closed-loop step in the simulated station, both on a 2-core CPU. Every object is a handful of planar
facets (shoe upper, sole, the two side profiles, box rim/walls/floor); each facet is projected with
the pinhole model, filled with OpenCV, its depth computed exactly by a ray-plane intersection and
composited through a z-buffer with back-face culling. That is enough for the cues perception needs:

- top state: the upper's outline with the collar opening (dark, deeper in depth), laces or straps;
- side state: the profile; the medial (inside) face shows the arch (sole colour rising into the
  upper, the face cut away under the arch), the lateral (outside) face is flatter and may carry a
  mark. For a raised heel both profiles have the same big arch and only a faint shade can tell them
  apart (as in the paper);
- bottom state: the sole with tread;
- the open box with wall thickness and its floor lower in depth.

What a shoe type looks like is catalogue data (:class:`domain.catalogue.ShoeAppearance`, the shoe
file's ``appearance:``), found by the snapshot's type name: the models given to the :class:`Renderer`
first, then the catalogue's file of that name. A type found in neither is an error naming the file
looked for, never drawn as another type.

Depth is the optical-frame z in mm (what a D415 reports), with relative and absolute noise, dropped
pixels at depth edges and random holes (0 = no reading). Labels (pixel keypoints, visibility)
come from :func:`domain.scene.shoe_keypoints_world`, never from the drawing.

A shoe whose pose lies partly below the table (e.g. ``ShoePose.on_table`` with the origin on the
table in the side state) is rendered resting on the table: it is lifted until its lowest corner
touches the table, and its labels are computed from the lifted pose.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from domain.catalogue import CatalogueError, ShoeAppearance, ShoeModel, load_shoe
from domain.scene import (
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeState,
    VisibleSide,
    default_camera_pose,
    shoe_keypoints_world,
)
from hal.messages import CameraIntrinsics, D415_COLOR_640x480

Color = tuple[float, float, float]


@dataclass(frozen=True)
class ShoeLabel:
    """Ground truth of one rendered shoe: pixel keypoints (5x2, KEYPOINT_ORDER), visibility, bbox.

    ``bbox`` is (x, y, w, h) of the pixels where the shoe is drawn (after occlusion), ``in_view``
    says whether all of it lies inside the image.
    """

    name: str
    shoe_type: str
    keypoints: NDArray[np.float64]
    visible: tuple[bool, ...]
    bbox: tuple[int, int, int, int]
    state: ShoeState
    visible_side: VisibleSide | None
    in_box: bool
    in_view: bool
    pose: ShoePose


@dataclass(frozen=True)
class _Facet:
    """A planar polygon in world coordinates with a flat colour and an optional line pattern."""

    points: NDArray[np.float64]  # N x 3, world
    normal: NDArray[np.float64]  # outward unit normal, world (the side a camera must be on to see it)
    color: Color
    owner: int  # 0 = table/box, k = shoe k-1 + 1
    pattern: str = ""  # "tread" | "laces" | ""
    pattern_axis: NDArray[np.float64] | None = None  # world direction the pattern lines run across


STRAP_WIDTH = 0.06
"""Width of one strap of an open upper, fraction of the shoe length."""
LACES_COLOR: Color = (235.0, 235.0, 235.0)


# Top outline half-widths (fraction of W/2) of the lateral and medial edge along u = (x + L/2) / L.
_U = np.array([0.0, 0.02, 0.06, 0.14, 0.30, 0.50, 0.68, 0.80, 0.90, 0.96, 0.99, 1.0])
_LATERAL = np.array([0.0, 0.45, 0.70, 0.82, 0.88, 0.96, 1.0, 0.95, 0.78, 0.52, 0.25, 0.0])
_MEDIAL = np.array([0.0, 0.45, 0.70, 0.80, 0.66, 0.86, 1.0, 0.97, 0.82, 0.58, 0.28, 0.0])

# Side profile: upper contour z/H along u (heel counter, collar, topline, vamp, toe).
_PROFILE_U = np.array([0.0, 0.01, 0.05, 0.14, 0.30, 0.45, 0.62, 0.80, 0.92, 0.98, 1.0])
_PROFILE_Z = np.array([0.08, 0.65, 0.94, 0.80, 1.0, 0.82, 0.62, 0.48, 0.38, 0.22, 0.05])
_HEEL_PROFILE_Z = np.array([0.70, 0.90, 1.0, 0.95, 1.0, 0.75, 0.50, 0.38, 0.30, 0.18, 0.04])


def _outline(style: ShoeAppearance, length: float, width: float, sign: float, scale: float = 1.0,
             u_range: tuple[float, float] = (0.0, 1.0), n: int = 24) -> NDArray[np.float64]:
    """Top outline in the shoe XY plane (N x 2). ``sign`` = +1 when the lateral edge is at +Y."""
    u = np.linspace(u_range[0], u_range[1], n)
    lat = np.interp(u, _U, _LATERAL) * width / 2 * scale
    med = np.interp(u, _U, _MEDIAL) * width / 2 * scale
    if style.pointed_toe:  # narrower, tapering over the front quarter
        taper = np.clip((1.0 - u) / 0.25, 0.3, 1.0)
        lat, med = lat * 0.9 * np.where(u > 0.75, taper, 1.0), med * 0.9 * np.where(u > 0.75, taper, 1.0)
    x = (u - 0.5) * length
    lateral = np.stack([x, sign * lat], axis=1)
    medial = np.stack([x, -sign * med], axis=1)[::-1]
    return np.concatenate([lateral, medial])


def _flank(style: ShoeAppearance, length: float, width: float, sign: float, lateral: bool, inner_scale: float,
           u_range: tuple[float, float] = (0.12, 0.88), n: int = 14) -> NDArray[np.float64]:
    """Band (N x 2, shoe XY) between one edge of the outline and the same edge scaled by ``inner_scale``."""
    outer = _outline(style, length, width, sign, 1.0, u_range, n)
    inner = _outline(style, length, width, sign, inner_scale, u_range, n)
    half = slice(0, n) if lateral else slice(n, 2 * n)
    return np.concatenate([outer[half], inner[half][::-1]])


def _mix(a: Color, b: Color, f: float) -> Color:
    return (a[0] * (1 - f) + b[0] * f, a[1] * (1 - f) + b[1] * f, a[2] * (1 - f) + b[2] * f)


def _ellipse(cx: float, cy: float, ax: float, ay: float, n: int = 16) -> NDArray[np.float64]:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([cx + ax * np.cos(t), cy + ay * np.sin(t)], axis=1)


def _profile(style: ShoeAppearance, length: float, height: float, medial: bool) -> tuple[
        NDArray[np.float64], list[NDArray[np.float64]]]:
    """Side profile (N x 2 in the shoe XZ plane) and the sole polygons drawn on it."""
    u = np.linspace(0.0, 1.0, 22)
    z_top = np.interp(u, _PROFILE_U, _HEEL_PROFILE_Z if style.raised_heel else _PROFILE_Z) * height
    if style.raised_heel:
        # sole line: rises from the forefoot to the heel seat
        z_bot = np.interp(u, [0.0, 0.12, 0.35, 0.62, 1.0], [0.55, 0.55, 0.30, 0.0, 0.0]) * height
        arch_bump = 0.03 + style.inside_arch_rise if medial else 0.0
        z_bot = z_bot + arch_bump * height * np.exp(-((u - 0.45) / 0.12) ** 2)
        z_top = np.maximum(z_top, z_bot + 0.12 * height)
    else:
        rise = style.inside_arch_rise if medial else 0.03
        z_bot = rise * height * np.exp(-((u - 0.45) / (0.14 if medial else 0.11)) ** 2)
    x = (u - 0.5) * length
    upper = np.concatenate([np.stack([x, z_top], 1), np.stack([x, z_bot], 1)[::-1]])
    band = style.sole_band
    soles = [np.concatenate([np.stack([x, z_bot + band * height], 1), np.stack([x, z_bot], 1)[::-1]])]
    if style.heel_post:  # stiletto post under the heel seat
        post_x = np.array([0.0, 0.05, 0.04, 0.01]) * length - length / 2 + 0.02 * length
        soles.append(np.stack([post_x, np.array([0.0, 0.0, 0.56, 0.56]) * height], 1))
    return upper, soles


def _scale(c: Color, f: float) -> Color:
    return (min(255.0, c[0] * f), min(255.0, c[1] * f), min(255.0, c[2] * f))


def shoe_facets(shoe: ShoeInScene, owner: int, style: ShoeAppearance) -> list[_Facet]:
    """The planar facets of a shoe drawn with ``style`` in world coordinates (upper, opening, sole, profiles)."""
    length, width, height = shoe.size.length, shoe.size.width, shoe.size.height
    sign = shoe.handedness.outside_sign  # lateral face along +Y for a left shoe
    rot = np.array(shoe.pose.rotation)
    pos = np.array(shoe.pose.position)

    def world(local: NDArray[np.float64]) -> NDArray[np.float64]:
        placed: NDArray[np.float64] = local @ rot.T + pos
        return placed

    def at_z(xy: NDArray[np.float64], z: float) -> NDArray[np.float64]:
        return world(np.column_stack([xy, np.full(len(xy), z)]))

    def at_y(xz: NDArray[np.float64], y: float) -> NDArray[np.float64]:
        return world(np.column_stack([xz[:, 0], np.full(len(xz), y), xz[:, 1]]))

    facets: list[_Facet] = []
    x_axis, up, down = rot[:, 0], rot[:, 2], -rot[:, 2]
    # --- upper seen from above (normal +Z): rim, instep, opening, laces/straps
    outline = _outline(style, length, width, sign)
    if style.collar_opening is None:  # an open upper: footbed, lining, straps
        facets.append(_Facet(at_z(outline, 0.22 * height), up, style.sole, owner))
        facets.append(_Facet(at_z(_outline(style, length, width, sign, 0.85), 0.26 * height), up, style.lining,
                             owner))
        for u0 in style.straps:
            strap = _outline(style, length, width, sign, 1.0, (u0, u0 + STRAP_WIDTH), 6)
            facets.append(_Facet(at_z(strap, 0.7 * height), up, style.upper, owner))
    else:
        facets.append(_Facet(at_z(outline, 0.45 * height), up, _scale(style.upper, 0.85), owner))
        instep = _outline(style, length, width, sign, 0.72, (0.05, 0.86), 16)
        facets.append(_Facet(at_z(instep, 0.78 * height), up, style.upper, owner))
        cu, hl, hw = style.collar_opening
        opening = _ellipse((cu - 0.5) * length, 0.0, hl * length, hw * width)
        facets.append(_Facet(at_z(opening, 0.85 * height), up, style.lining, owner))
        if style.laces:
            lace = np.array([[-0.17, -0.12], [0.20, -0.10], [0.20, 0.10], [-0.17, 0.12]]) * [length, width]
            facets.append(_Facet(at_z(lace, 0.86 * height), up, LACES_COLOR, owner, "laces", x_axis))
    # --- the flanks seen from above (both side faces as the outline's edges): lateral with its mark,
    # medial darker and, where the arch is cut out, the sole showing under it
    rim_z = (0.22 if style.open_upper else 0.45) * height + 0.002
    inner_scale = 0.85 if style.open_upper else 0.72
    for lateral in (True, False):
        band = _flank(style, length, width, sign, lateral, inner_scale)
        if lateral:
            tone = _mix(style.upper, style.outside_mark, 0.6) if style.outside_mark else _scale(style.upper, 0.9)
        else:
            tone = _scale(style.upper, 0.85 * style.inside_shade)
        facets.append(_Facet(at_z(band, rim_z), up, tone, owner))
        if not lateral and style.inside_arch_rise > 0:
            arch = _flank(style, length, width, sign, False, 0.9, (0.32, 0.58), 8)
            facets.append(_Facet(at_z(arch, rim_z + 0.001), up, style.sole, owner))
    # --- sole (normal -Z): outline with tread
    facets.append(_Facet(at_z(outline, 0.0), down, style.sole, owner, "tread" if style.tread else "", x_axis))
    heel_block = _outline(style, length, width, sign, 0.8, (0.03, 0.25), 8)
    facets.append(_Facet(at_z(heel_block, -0.002), down, _scale(style.sole, 0.8), owner))
    # --- the two side profiles, normals +Y and -Y
    for face_sign in (1.0, -1.0):
        medial = face_sign != sign
        upper, soles = _profile(style, length, height, medial)
        shade = style.inside_shade if medial else 1.0
        y = face_sign * width / 2 * 0.92
        side = face_sign * rot[:, 1]
        facets.append(_Facet(at_y(upper, y), side, _scale(style.upper, shade), owner))
        for sole in soles:
            facets.append(_Facet(at_y(sole, y + face_sign * 0.001), side, _scale(style.sole, shade), owner))
        if style.outside_mark is not None and not medial:  # lateral logo stripe / trim / buckle
            mark = np.array([[-0.12, 0.30], [0.18, 0.62], [0.26, 0.62], [-0.02, 0.30]]) * [length, height]
            facets.append(_Facet(at_y(mark, y + face_sign * 0.0015), side, style.outside_mark, owner))
        if style.collar_opening is not None:  # collar notch where the opening meets the top line
            cu, hl, _ = style.collar_opening
            notch = np.array([[(cu - hl - 0.5) * length, 0.90 * height], [(cu + hl - 0.5) * length, 0.96 * height],
                              [(cu + hl - 0.5) * length, 1.0 * height], [(cu - hl - 0.5) * length, 0.96 * height]])
            facets.append(_Facet(at_y(notch, y + face_sign * 0.002), side, style.lining, owner))
    return facets


def rest_on_table(shoe: ShoeInScene, table_z: float) -> ShoeInScene:
    """The shoe lifted so its lowest bounding-box corner is not below the table (unchanged if held)."""
    if shoe.held:
        return shoe
    length, width, height = shoe.size.length, shoe.size.width, shoe.size.height
    corners = np.array([[sx * length / 2, sy * width / 2, z] for sx in (-1, 1) for sy in (-1, 1)
                        for z in (0.0, height)])
    rot = np.array(shoe.pose.rotation)
    lowest = float((corners @ rot.T)[:, 2].min() + shoe.pose.position[2])
    if lowest >= table_z - 1e-9:
        return shoe
    pos = np.array(shoe.pose.position) + [0.0, 0.0, table_z - lowest]
    return dataclasses.replace(shoe, pose=ShoePose.from_matrix(pos, rot))


@dataclass(frozen=True)
class Look:
    """How a station looks apart from its shoes: table colour and texture, box colour, lighting.

    A real station looks the same all through a run (one table, one box stock, one lamp), so the
    simulated station draws its look once (:meth:`Renderer.__init__` with ``look="station"``); only
    the sensor's noise changes from frame to frame. Training scenes draw a new look per frame
    (``look="frame"``), so the network sees many stations.
    """

    table_rgb: tuple[float, float, float]
    texture: int
    box_rgb: tuple[float, float, float]
    gain: float
    tint: tuple[float, float, float]
    gradient: tuple[float, float]

    @classmethod
    def draw(cls, rng: np.random.Generator, textures: int) -> Look:
        table = (rng.uniform(90, 200), rng.uniform(90, 190), rng.uniform(80, 180))
        texture = int(rng.integers(textures))
        box = (175 + rng.uniform(-25, 25), 140 + rng.uniform(-20, 20), 95 + rng.uniform(-20, 20))
        gain = rng.uniform(0.75, 1.2)
        tint = rng.uniform(0.92, 1.08, 3)
        gx, gy = rng.uniform(-0.15, 0.15, 2)
        return cls(table, texture, box, float(gain), (float(tint[0]), float(tint[1]), float(tint[2])),
                   (float(gx), float(gy)))


PLAIN_LOOK = Look((150.0, 140.0, 125.0), 0, (175.0, 140.0, 95.0), 1.0, (1.0, 1.0, 1.0), (0.0, 0.0))
"""The look of ``noise=False`` frames (tests): mid-grey table, no lighting variation."""

LOOKS = ("frame", "station")


def box_facets(snapshot: SceneSnapshot, base: tuple[float, float, float]) -> list[_Facet]:
    """Rim, inner walls and floor of the open box (only faces a camera above can see), in colour ``base``."""
    box = snapshot.box
    c = np.array(box.center, dtype=float)
    length, width, height = box.size
    t = box.wall
    ex, ey, ez = box.x_axis, box.y_axis, np.array([0.0, 0.0, 1.0])

    def pt(x: float, y: float, z: float) -> NDArray[np.float64]:
        return c + ex * x + ey * y + ez * z

    hl, hw = length / 2, width / 2
    inner = _scale(base, 0.75)
    floor_z = 0.003
    facets = [_Facet(np.array([pt(-hl, -hw, floor_z), pt(hl, -hw, floor_z), pt(hl, hw, floor_z),
                               pt(-hl, hw, floor_z)]), ez, _scale(base, 0.9), 0)]
    inner_corners = [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]
    outer_corners = [(-hl - t, -hw - t), (hl + t, -hw - t), (hl + t, hw + t), (-hl - t, hw + t)]
    for i in range(4):
        (x0, y0), (x1, y1) = inner_corners[i], inner_corners[(i + 1) % 4]
        (a0, b0), (a1, b1) = outer_corners[i], outer_corners[(i + 1) % 4]
        mid = pt((x0 + x1) / 2, (y0 + y1) / 2, 0.0) - c
        inward = -mid / np.linalg.norm(mid)
        facets.append(_Facet(np.array([pt(x0, y0, floor_z), pt(x0, y0, height), pt(x1, y1, height),
                                       pt(x1, y1, floor_z)]), inward, inner, 0))
        facets.append(_Facet(np.array([pt(x0, y0, height), pt(a0, b0, height), pt(a1, b1, height),
                                       pt(x1, y1, height)]), ez, _scale(base, 1.1), 0))
        # outer wall (seen when the camera is not straight above)
        facets.append(_Facet(np.array([pt(a0, b0, 0.0), pt(a1, b1, 0.0), pt(a1, b1, height),
                                       pt(a0, b0, height)]), -inward, _scale(base, 0.95), 0))
    return facets


class Overlay(Protocol):
    """Something drawn into a frame besides the snapshot's table, box and shoes (hal.sim.board's board).

    Called after the facets and before lighting and noise, so it is lit and noisy like the rest;
    it must draw only where it is nearer than ``zbuf`` (optical-frame depth, m) and update ``zbuf``.
    """

    def draw(self, renderer: Renderer, color: NDArray[np.float32], zbuf: NDArray[np.float64]) -> None: ...


class Renderer:
    """Draws :class:`SceneSnapshot` values as the D415 above the table would see them.

    ``seed`` drives the look (:class:`Look`) and the noise (each call draws new noise from the same
    stream); ``look="station"`` draws the look once, as a station looks all through a run,
    ``look="frame"`` a new one per frame (training scenes). ``noise=False`` gives clean images and
    exact depth in :data:`PLAIN_LOOK` (for tests). ``shoes``: the models of the types it
    may draw that are not catalogue files of their name (a type loaded from its own file); any other type
    is looked up in the catalogue by name when first drawn (:meth:`appearance_of`).
    """

    def __init__(self, intrinsics: CameraIntrinsics = D415_COLOR_640x480,
                 world_T_camera: NDArray[np.float64] | None = None, seed: int = 0, noise: bool = True,
                 shoes: Iterable[ShoeModel] = (), look: str = "frame") -> None:
        if look not in LOOKS:
            raise ValueError(f"look {look!r}: expected one of {', '.join(LOOKS)}")
        self._appearances: dict[str, ShoeAppearance] = {m.name: m.appearance for m in shoes}
        self.intrinsics = intrinsics
        self.world_T_camera = default_camera_pose() if world_T_camera is None else np.asarray(world_T_camera, float)
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        k = intrinsics
        u, v = np.meshgrid(np.arange(k.width) + 0.0, np.arange(k.height) + 0.0)
        self._rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
        self._cam_R = self.world_T_camera[:3, :3]
        self._cam_t = self.world_T_camera[:3, 3]
        self._table_cache: dict[float, NDArray[np.float64]] = {}
        self._textures = [self._make_texture(i) for i in range(4)]
        self.look: Look | None = Look.draw(self._rng, len(self._textures)) if look == "station" and noise else None
        """The station's look when drawn once (``look="station"``), else None (a new one per frame)."""
        # noise banks, drawn once: per frame a random bank entry is shifted by a random offset
        bank_rng = np.random.default_rng(seed + 7919)
        self._color_noise = bank_rng.normal(0, 1, (2, intrinsics.height, intrinsics.width, 3)).astype(np.float32)
        self._depth_noise = bank_rng.normal(0, 1, (2, intrinsics.height, intrinsics.width)).astype(np.float32)
        self._hole_noise = bank_rng.random((2, intrinsics.height, intrinsics.width)).astype(np.float32)
        self.light = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])

    def appearance_of(self, shoe_type: str) -> ShoeAppearance:
        """How ``shoe_type`` is drawn: a model given to the renderer, else the catalogue's file of that name.

        Raises :class:`CatalogueError` naming the file looked for (or the key at fault in it) when the
        type is in neither: a shoe is never drawn as another type.
        """
        found = self._appearances.get(shoe_type)
        if found is None:
            try:
                found = load_shoe(shoe_type).appearance
            except CatalogueError as exc:
                raise CatalogueError(exc.file, exc.key, f"{exc.problem} (the camera cannot draw shoe type "
                                     f"{shoe_type!r}: give its model to the renderer, Renderer(shoes=[model]))"
                                     ) from exc
            self._appearances[shoe_type] = found
        return found

    # ------------------------------------------------------------------ geometry helpers
    def to_camera(self, points_world: NDArray[np.float64]) -> NDArray[np.float64]:
        points: NDArray[np.float64] = (np.asarray(points_world) - self._cam_t) @ self._cam_R
        return points

    def project(self, points_world: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel coordinates (N x 2) of world points."""
        pc = self.to_camera(points_world)
        k = self.intrinsics
        z = np.maximum(pc[:, 2], 1e-6)
        return np.stack([k.fx * pc[:, 0] / z + k.cx, k.fy * pc[:, 1] / z + k.cy], axis=1)

    def table_depth(self, table_z: float) -> NDArray[np.float64]:
        """Optical-frame depth (m) of the table plane at every pixel (inf where not seen)."""
        key = round(float(table_z), 6)
        if key not in self._table_cache:
            n_c = self._cam_R.T @ np.array([0.0, 0.0, 1.0])
            c = n_c @ self.to_camera(np.array([[0.0, 0.0, table_z]]))[0]
            denom = self._rays @ n_c
            with np.errstate(divide="ignore", invalid="ignore"):
                t = c / denom
            self._table_cache[key] = np.where((t > 0) & np.isfinite(t), t, np.inf)
        return self._table_cache[key]

    def _make_texture(self, kind: int) -> NDArray[np.float64]:
        k = self.intrinsics
        rng = np.random.default_rng(1000 + kind)
        small = rng.normal(0, 1, (k.height // 8 + 1, k.width // 8 + 1))
        tex = cv2.resize(small, (k.width, k.height), interpolation=cv2.INTER_CUBIC)
        if kind == 1:  # wood grain
            yy = np.arange(k.height)[:, None] + 6 * tex
            tex = np.sin(yy / 3.0) + 0.3 * tex
        elif kind == 2:  # fine speckle
            tex = tex * 0.5 + rng.normal(0, 0.6, (k.height, k.width))
        elif kind == 3:  # tiles
            xx, yy = np.meshgrid(np.arange(k.width), np.arange(k.height))
            tex = 0.8 * (((xx // 60) + (yy // 60)) % 2 - 0.5) + 0.2 * tex
        return tex.astype(np.float32)

    # ------------------------------------------------------------------ rendering
    def render(self, snapshot: SceneSnapshot, overlays: Sequence[Overlay] = ()
               ) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        """Colour (HxWx3 uint8 RGB) and depth (HxW uint16 mm, 0 = hole) of the snapshot (and ``overlays``)."""
        color, depth, _ = self.render_labelled(snapshot, overlays)
        return color, depth

    def render_labelled(self, snapshot: SceneSnapshot, overlays: Sequence[Overlay] = ()
                        ) -> tuple[NDArray[np.uint8], NDArray[np.uint16], list[ShoeLabel]]:
        """As :meth:`render`, plus one :class:`ShoeLabel` per shoe of the snapshot (same order).

        The labels ignore ``overlays`` (an overlay hiding a shoe does not shrink its bbox).
        """
        k = self.intrinsics
        rng = self._rng
        zbuf = self.table_depth(snapshot.table_z).copy()
        owner = np.zeros((k.height, k.width), np.int16)
        look = PLAIN_LOOK if not self.noise else self.look or Look.draw(rng, len(self._textures))
        color = np.empty((k.height, k.width, 3), np.float32)
        color[:] = np.array(look.table_rgb, np.float32)
        color += (self._textures[look.texture] * (12.0 if self.noise else 6.0))[..., None]

        shoes = [rest_on_table(s, snapshot.table_z) for s in snapshot.shoes]
        facets = box_facets(snapshot, look.box_rgb)
        for i, shoe in enumerate(shoes):
            facets.extend(shoe_facets(shoe, i + 1, self.appearance_of(shoe.shoe_type)))
        for f in facets:
            self._draw_facet(f, color, zbuf, owner)
        for overlay in overlays:
            overlay.draw(self, color, zbuf)

        if self.noise:
            yy = np.linspace(-1, 1, k.height)[:, None]
            xx = np.linspace(-1, 1, k.width)[None, :]
            gx, gy = look.gradient
            shading = (1.0 + gx * xx + gy * yy - 0.12 * (xx ** 2 + yy ** 2)).astype(np.float32)
            color *= (look.gain * shading)[..., None] * np.array(look.tint, np.float32)
            color += 3.0 * self._noise(self._color_noise, rng)
        color_u8 = np.clip(color, 0, 255).astype(np.uint8)
        depth_mm = self._depth_image(zbuf, rng)
        labels = [self._label(shoe, owner, i + 1) for i, shoe in enumerate(shoes)]
        return color_u8, depth_mm, labels

    def _draw_facet(self, f: _Facet, color: NDArray[np.float32], zbuf: NDArray[np.float64],
                    owner: NDArray[np.int16]) -> None:
        k = self.intrinsics
        pc = self.to_camera(f.points)
        if np.any(pc[:, 2] <= 0.01):
            return
        # plane of the facet in the camera frame; cull faces looking away from the camera
        normal = self._cam_R.T @ f.normal
        offset = float(normal @ pc.mean(axis=0))
        if offset >= -1e-6:  # the camera (origin) sees the face only from the normal's side
            return
        px = np.stack([k.fx * pc[:, 0] / pc[:, 2] + k.cx, k.fy * pc[:, 1] / pc[:, 2] + k.cy], 1)
        x0, y0 = np.floor(px.min(0)).astype(int)
        x1, y1 = np.ceil(px.max(0)).astype(int) + 1
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, k.width), min(y1, k.height)
        if x1 <= x0 or y1 <= y0:
            return
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(mask, [np.round((px - [x0, y0]) * 4).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=2)
        if not mask.any():
            return
        rays = self._rays[y0:y1, x0:x1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = offset / (rays @ normal)
        sub_z = zbuf[y0:y1, x0:x1]
        win = (mask > 0) & (t > 0) & (t < sub_z - 1e-5)
        if not win.any():
            return
        lambert = 0.55 + 0.45 * abs(float(f.normal @ self.light))
        patch = np.empty((y1 - y0, x1 - x0, 3), np.float32)
        patch[:] = np.array(f.color, np.float32) * lambert
        if f.pattern and f.pattern_axis is not None:
            self._draw_pattern(patch, f, px - [x0, y0])
        sub_z[win] = t[win]
        owner[y0:y1, x0:x1][win] = f.owner
        color[y0:y1, x0:x1][win] = patch[win]

    def _draw_pattern(self, patch: NDArray[np.float32], f: _Facet, px: NDArray[np.float64]) -> None:
        """Tread bars or lace crossings, drawn across the projected shoe axis."""
        assert f.pattern_axis is not None
        c0 = f.points.mean(axis=0)
        a = self.project(np.array([c0, c0 + 0.01 * f.pattern_axis]))
        d = a[1] - a[0]
        d /= max(np.linalg.norm(d), 1e-9)
        perp = np.array([-d[1], d[0]])
        centre = px.mean(axis=0)
        extent = float(np.linalg.norm(px - centre, axis=1).max())
        step = 6.0 if f.pattern == "tread" else 9.0
        dark = tuple(float(v) * (0.55 if f.pattern == "tread" else 0.4) for v in patch[0, 0])
        for s in np.arange(-extent, extent, step):
            p = centre + d * s
            q0, q1 = p - perp * extent, p + perp * extent
            cv2.line(patch, tuple(int(v) for v in q0), tuple(int(v) for v in q1), dark, 2)

    @staticmethod
    def _noise(bank: NDArray[np.float32], rng: np.random.Generator) -> NDArray[np.float32]:
        """A noise field from the bank, rolled by a random offset (cheap fresh-looking noise per frame)."""
        field = bank[int(rng.integers(len(bank)))]
        return np.roll(field, (int(rng.integers(field.shape[0])), int(rng.integers(field.shape[1]))), axis=(0, 1))

    def _depth_image(self, zbuf: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.uint16]:
        depth = np.where(np.isfinite(zbuf), zbuf * 1000.0, 0.0)
        if self.noise:
            k = self.intrinsics
            edges = cv2.morphologyEx(depth.astype(np.float32), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 15.0
            depth = depth * (1.0 + rng.normal(0, 0.0008)) + 1.2 * self._noise(self._depth_noise, rng)
            drop = edges & (self._noise(self._hole_noise, rng) < 0.5)
            holes = np.zeros((k.height, k.width), np.uint8)
            for _ in range(int(rng.integers(3, 12))):
                cx, cy = int(rng.integers(k.width)), int(rng.integers(k.height))
                cv2.circle(holes, (cx, cy), int(rng.integers(1, 5)), 1, -1)
            depth[drop | (holes > 0)] = 0.0
        return np.clip(np.round(depth), 0, 65535).astype(np.uint16)

    def _label(self, shoe: ShoeInScene, owner: NDArray[np.int16], index: int) -> ShoeLabel:
        points, visible = shoe_keypoints_world(shoe)
        k = self.intrinsics
        ys, xs = np.nonzero(owner == index)
        if len(xs):
            bbox = (int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1))
        else:
            bbox = (0, 0, 0, 0)
        corners = np.array([[sx * shoe.size.length / 2, sy * shoe.size.width / 2, z] for sx in (-1, 1)
                            for sy in (-1, 1) for z in (0.0, shoe.size.height)])
        proj = self.project(corners @ np.array(shoe.pose.rotation).T + np.array(shoe.pose.position))
        in_view = bool(np.all((proj >= 0) & (proj < [k.width, k.height])))
        return ShoeLabel(shoe.name, shoe.shoe_type, self.project(points), visible, bbox, shoe.state,
                         shoe.visible_side, shoe.in_box, in_view, shoe.pose)
