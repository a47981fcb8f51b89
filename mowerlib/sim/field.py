"""Field-style camera images: a domain-randomised stand-in for a real yard.

What varies per image (Tobin et al. 2017 found texture diversity and distractors matter most):

- ground: one of a bank of procedural textures (grass of many hues and blade densities, dirt
  patches, gravel, paving), laid on the ground plane and seen in perspective, shifted, rotated
  and colour-jittered per image;
- the mower: a box-shaped body of a random colour with shaded sides, wheels, a soft shadow;
- marker 1: a red round stop button (a disc with a darker rim and a highlight);
- marker 2: a logo-like emblem (a dark plate carrying a light mark);
- distractors on the ground: other red and dark shapes (flowers, toys, stones);
- lighting: the sun's elevation over a whole day, noon to dusk (`mowerlib.sim.daylight`:
  exposure, colour, sensor gain, how hard the shadows are), then gain, white balance and
  gamma; soft cast shadows across the scene;
- the camera: its pose jittered by up to ±2 cm and ±1° from the nominal one, so the labels
  come from the jittered geometry the image was drawn with;
- an occluder (a leaf or a branch) hiding a marker in some frames (that marker is labelled
  absent);
- optics and sensor: Gaussian or motion blur, sensor noise, JPEG compression.

Labels are the exact bounding boxes of what is drawn: the projected disc of the stop button
and the projected plate of the logo, clipped to the image; a marker less than half inside the
image or hidden by an occluder is absent.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.sim.daylight import WHOLE_DAY, DaylightConfig, draw_light
from mowerlib.sim.ground import TEXTURE_SCALE_PX_PER_M, make_ground_texture
from mowerlib.sim.optics import develop, develop_box, draw_optics, jpeg, jpeg_box
from mowerlib.sim.palette import BODY_COLOURS, DISTRACTOR_COLOURS, random_colour
from mowerlib.sim.projection import ground_homography, mower_to_world, project_world

__all__ = ["FieldRenderer", "FieldStyleConfig", "RenderedFrame", "make_ground_texture"]

_SHIFT = 4  # cv2 fixed-point bits (1/16 px)
# a crop around the soft shadow that blurs it as the whole frame does: the blur (σ 3 px) reads
# and spreads 12 px, so twice that and the anti-aliased edge
_SHADOW_CROP_PX = 28


@dataclass(frozen=True)
class FieldStyleConfig:
    """Ranges of the randomisation; each image draws its own values from them."""

    n_textures: int = 24  # ground textures in the renderer's bank
    camera_jitter_m: float = 0.02  # ± on each camera coordinate
    camera_jitter_deg: float = 1.0  # ± on pitch, yaw and roll
    n_distractors: tuple[int, int] = (2, 9)
    occlusion_probability: float = 0.15  # frames with one marker hidden (labelled absent)
    shadow_probability: float = 0.5
    blur_sigma_px: tuple[float, float] = (0.0, 0.9)
    motion_blur_probability: float = 0.2
    noise_sigma: tuple[float, float] = (0.0, 7.0)  # grey levels
    jpeg_quality: tuple[int, int] = (45, 95)
    gain: tuple[float, float] = (0.65, 1.35)
    stop_button_radius_m: float = 0.03
    daylight: DaylightConfig = WHOLE_DAY  # the sun elevations the frames are lit at


@dataclass
class RenderedFrame:
    """One rendered image and its labels."""

    image: np.ndarray  # (H, W, 3) uint8 RGB
    boxes_px: np.ndarray  # (2, 4) x0, y0, x1, y1 in continuous pixel coordinates; NaN if absent
    present: np.ndarray  # (2,) bool
    geometry: Geometry  # the (jittered) geometry the frame was drawn with


class FieldRenderer:
    """Draws field-style frames; one renderer holds a bank of ground textures.

    `render(pose, rng)` draws one frame at the true pose (X m, Y m, θ rad) with its own
    random scene, returning a `RenderedFrame` with labels.
    """

    def __init__(
        self,
        geometry_config: GeometryConfig | None = None,
        style: FieldStyleConfig | None = None,
        seed: int | np.random.Generator = 0,
    ) -> None:
        self.geometry_config = geometry_config or GeometryConfig()
        self.style = style or FieldStyleConfig()
        rng = np.random.default_rng(seed)
        self.textures = [make_ground_texture(rng) for _ in range(self.style.n_textures)]
        # a scene drawn again (the same generator state: a trial's camera) develops only the
        # part of the frame the mower changed; False develops every frame whole (the same
        # bytes, slower: what tests/test_field_render_cache.py compares against)
        self.partial_updates = True
        self._drawn: list | None = None  # boxes drawn on, while tracking a frame's changes
        self._noise_memo: dict = {}
        self.width = self.geometry_config.image_width
        self.height = self.geometry_config.image_height

    # ------------------------------------------------------------------ scene pieces
    def _jittered_geometry(self, rng: np.random.Generator) -> Geometry:
        s, cfg = self.style, self.geometry_config
        j, a = s.camera_jitter_m, s.camera_jitter_deg
        return Geometry(
            dataclasses.replace(
                cfg,
                camera_x_m=cfg.camera_x_m + rng.uniform(-j, j),
                camera_y_m=cfg.camera_y_m + rng.uniform(-j, j),
                camera_height_m=cfg.camera_height_m + rng.uniform(-j, j),
                camera_pitch_deg=cfg.camera_pitch_deg + rng.uniform(-a, a),
                camera_yaw_deg=cfg.camera_yaw_deg + rng.uniform(-a, a),
                camera_roll_deg=cfg.camera_roll_deg + rng.uniform(-a, a),
            )
        )

    def _ground(self, geometry: Geometry, rng: np.random.Generator) -> np.ndarray:
        texture = self.textures[int(rng.integers(len(self.textures)))]
        th, tw = texture.shape[:2]
        # texel (i, j) ↔ ground point: rotate by a random angle about a random center
        angle = rng.uniform(0, 2 * np.pi)
        ca, sa = math.cos(angle), math.sin(angle)
        scale = TEXTURE_SCALE_PX_PER_M * rng.uniform(0.8, 1.25)
        cx, cy = tw / 2 + rng.uniform(-50, 50), th / 2 + rng.uniform(-50, 50)
        ground_to_texel = np.array([
            [scale * ca, -scale * sa, cx],
            [scale * sa, scale * ca, cy - scale * 1.0],  # texture centered near Y = −1 m
            [0, 0, 1.0],
        ])  # fmt: skip
        ground_to_pixel = ground_homography(geometry, 0.0)
        texel_to_pixel = ground_to_pixel @ np.linalg.inv(ground_to_texel)
        image = cv2.warpPerspective(
            texture, texel_to_pixel, (self.width, self.height), flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )  # fmt: skip
        jitter = rng.uniform(0.85, 1.15, 3)
        return np.clip(image.astype(np.float32) * jitter, 0, 255)

    def _fill(self, image: np.ndarray, uv: np.ndarray, color, shift: int = _SHIFT,
              origin: tuple[int, int] = (0, 0)) -> None:  # fmt: skip
        """Fill the polygon `uv` (normalized image coordinates) on `image`, whose top-left
        pixel is the frame's `origin` (x, y): a crop of the frame draws what the frame would."""
        px = (uv + 1.0) * np.array([self.width, self.height]) / 2 - 0.5
        pts = np.round(px * (1 << shift)).astype(np.int32) - (np.array(origin) << shift)
        cv2.fillPoly(image, [pts], color, lineType=cv2.LINE_AA, shift=shift)
        if self._drawn is not None:  # (a dataset's frames never track: no work for them)
            self._touch(px)

    def _touch(self, px: np.ndarray, margin: int = 2) -> tuple[int, int, int, int]:
        """The box (y0, y1, x0, x1, clipped to the frame) of the pixels `px` (x, y) and
        `margin` px around them; noted as drawn on when tracking a frame's changes."""
        lo, hi = np.floor(px.min(axis=0)).astype(int), np.ceil(px.max(axis=0)).astype(int)
        box = (max(0, int(lo[1]) - margin), min(self.height, int(hi[1]) + 1 + margin),
               max(0, int(lo[0]) - margin), min(self.width, int(hi[0]) + 1 + margin))  # fmt: skip
        if self._drawn is not None and box[0] < box[1] and box[2] < box[3]:
            self._drawn.append(box)
        return box

    def _changed_box(self) -> tuple[int, int, int, int] | None:
        """The box (y0, y1, x0, x1) around every pixel drawn since tracking began, or None."""
        if not self._drawn:
            return None
        b = np.array(self._drawn)
        return int(b[:, 0].min()), int(b[:, 1].max()), int(b[:, 2].min()), int(b[:, 3].max())

    def _distractors(self, image: np.ndarray, rng: np.random.Generator) -> None:
        lo, hi = self.style.n_distractors
        for _ in range(int(rng.integers(lo, hi + 1))):
            kind, color = random_colour(rng, DISTRACTOR_COLOURS)
            center = (rng.uniform(0, self.width), rng.uniform(0, self.height))
            axes = (rng.uniform(1.5, 9), rng.uniform(1.0, 6))
            if rng.random() < 0.5:
                cv2.ellipse(image, (int(center[0] * 16), int(center[1] * 16)),
                            (int(axes[0] * 16), int(axes[1] * 16)), rng.uniform(0, 180), 0, 360,
                            tuple(float(c) for c in color), -1, cv2.LINE_AA, _SHIFT)  # fmt: skip
            else:
                n = int(rng.integers(3, 7))
                ang = np.sort(rng.uniform(0, 2 * np.pi, n))
                rad = rng.uniform(0.5, 1.0, n) * axes[0]
                pts = np.column_stack(
                    [center[0] + rad * np.cos(ang), center[1] + rad * np.sin(ang)]
                )
                cv2.fillPoly(image, [np.round(pts * 16).astype(np.int32)],
                             tuple(float(c) for c in color), cv2.LINE_AA, _SHIFT)  # fmt: skip

    def _mower(
        self, image: np.ndarray, geometry: Geometry, pose: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw body, wheels, stop button and logo; return their projected outlines (uv)."""
        cfg = geometry.config
        rear, front = -cfg.mower_rear_overhang_m, cfg.mower_length_m - cfg.mower_rear_overhang_m
        half, top = cfg.mower_width_m / 2, cfg.mower_top_height_m
        body, base = random_colour(rng, BODY_COLOURS)
        # soft shadow on the ground under and beside the body
        shadow_local = np.array(
            [
                [front + 0.05, half + 0.06, 0],
                [front + 0.05, -half - 0.06, 0],
                [rear - 0.05, -half - 0.06, 0],
                [rear - 0.05, half + 0.06, 0],
            ]
        )
        shadow_uv, _ = project_world(geometry, mower_to_world(pose, shadow_local))
        darkness = rng.uniform(0.3, 0.6)
        y0, y1, x0, x1 = 0, self.height, 0, self.width
        if self._drawn is not None:  # tracking changes: blur and darken around the shadow only
            px = (shadow_uv + 1.0) * np.array([self.width, self.height]) / 2 - 0.5
            y0, y1, x0, x1 = self._touch(px, margin=_SHADOW_CROP_PX)
        if y0 < y1 and x0 < x1:
            mask = np.zeros((y1 - y0, x1 - x0), np.float32)
            self._fill(mask, shadow_uv, 1.0, origin=(x0, y0))
            mask = cv2.GaussianBlur(mask, (0, 0), 3.0)
            image[y0:y1, x0:x1] *= (1 - darkness * mask)[..., None]
        # body: sides (far ones first), then the top
        corners = [(front, half), (front, -half), (rear, -half), (rear, half)]
        low = 0.06
        faces = []
        for k in range(4):
            (f0, l0), (f1, l1) = corners[k], corners[(k + 1) % 4]
            local = np.array([[f0, l0, low], [f1, l1, low], [f1, l1, top], [f0, l0, top]])
            world = mower_to_world(pose, local)
            uv, depth = project_world(geometry, world)
            faces.append((float(depth.mean()), uv, k))
        wheels = []
        for f, l in ((front - 0.08, half + 0.01), (front - 0.08, -half - 0.01),
                     (rear + 0.1, half + 0.01), (rear + 0.1, -half - 0.01)):  # fmt: skip
            rim = np.array([[f + 0.09 * math.cos(a), l, 0.09 + 0.09 * math.sin(a)]
                            for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)])  # fmt: skip
            uv, depth = project_world(geometry, mower_to_world(pose, rim))
            wheels.append((float(depth.mean()), uv))
        body_depth = float(np.mean([f[0] for f in faces]))
        for depth, uv in wheels:  # wheels behind the body first
            if depth > body_depth:
                self._fill(image, uv, (25.0, 25.0, 25.0))
        for _, uv, k in sorted(faces, key=lambda f: -f[0]):
            self._fill(image, uv, tuple(float(c) for c in base * (0.45 + 0.1 * k)))
        for depth, uv in wheels:
            if depth <= body_depth:
                self._fill(image, uv, (25.0, 25.0, 25.0))
        top_local = np.array([[f, l, top] for f, l in corners])
        top_uv, _ = project_world(geometry, mower_to_world(pose, top_local))
        self._fill(image, top_uv, tuple(float(c) for c in base * rng.uniform(0.9, 1.1)))
        # a highlight stripe across the top (plastic sheen)
        f_hi = rng.uniform(rear + 0.1, front - 0.1)
        stripe = np.array(
            [
                [f_hi + 0.04, half - 0.02, top],
                [f_hi + 0.04, -half + 0.02, top],
                [f_hi - 0.04, -half + 0.02, top],
                [f_hi - 0.04, half - 0.02, top],
            ]
        )
        uv, _ = project_world(geometry, mower_to_world(pose, stripe))
        self._fill(image, uv, tuple(float(c) for c in np.clip(base * 1.2, 0, 255)))

        # marker 1: the red stop button, a disc with a darker rim and a highlight
        r = self.style.stop_button_radius_m
        f1 = cfg.marker1_forward_m
        ring = np.linspace(0, 2 * np.pi, 32, endpoint=False)
        disc = np.column_stack([f1 + r * np.cos(ring), r * np.sin(ring), np.full(32, top)])
        disc_uv, _ = project_world(geometry, mower_to_world(pose, disc))
        red = rng.uniform([170, 0, 0], [240, 45, 40])
        self._fill(image, disc_uv, tuple(float(c) for c in red * 0.7))
        inner = disc.copy()
        inner[:, :2] = [f1, 0] + (disc[:, :2] - [f1, 0]) * 0.8
        self._fill(image, project_world(geometry, mower_to_world(pose, inner))[0],
                   tuple(float(c) for c in red))  # fmt: skip
        spot = disc.copy()
        spot[:, :2] = [f1 + 0.3 * r, 0.3 * r] + (disc[:, :2] - [f1, 0]) * 0.25
        self._fill(image, project_world(geometry, mower_to_world(pose, spot))[0],
                   tuple(float(c) for c in np.clip(red + 60, 0, 255)))  # fmt: skip
        # marker 2: the logo, a dark plate with a light emblem
        m2 = np.stack([geometry.corner_forward[1], geometry.corner_left[1], np.full(4, top)], 1)
        plate_uv, _ = project_world(geometry, mower_to_world(pose, m2))
        plate = rng.uniform([0, 0, 0], [45, 60, 40])
        self._fill(image, plate_uv, tuple(float(c) for c in plate))
        f2, hl, hw = cfg.marker2_forward_m, cfg.marker2_length_m / 2, cfg.marker2_width_m / 2
        emblem = np.array(
            [
                [f2 - 0.5 * hl, -0.6 * hw, top],
                [f2 + 0.6 * hl, -0.1 * hw, top],
                [f2 + 0.2 * hl, 0.6 * hw, top],
                [f2 - 0.3 * hl, 0.2 * hw, top],
            ]
        )
        emblem_uv, _ = project_world(geometry, mower_to_world(pose, emblem))
        mark = rng.uniform([180, 160, 0], [255, 230, 90])
        self._fill(image, emblem_uv, tuple(float(c) for c in mark))
        return disc_uv, plate_uv

    def _occlude(self, image: np.ndarray, box: np.ndarray, rng: np.random.Generator) -> None:
        """Cover a marker's whole box with a leaf- or branch-like shape."""
        x0, y0, x1, y1 = box
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        radius = max(x1 - x0, y1 - y0) * rng.uniform(0.8, 1.5) + 3
        n = 9
        ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 1)
        rad = radius * rng.uniform(1.0, 1.4, n)
        pts = np.column_stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)])
        color = rng.uniform([20, 60, 10], [90, 140, 60])
        cv2.fillPoly(image, [np.round(pts * 16).astype(np.int32)], tuple(float(c) for c in color),
                     cv2.LINE_AA, _SHIFT)  # fmt: skip
        if self._drawn is not None:
            self._touch(pts)

    def _develop_changes(self, image, light, optics, key) -> np.ndarray:
        """The frame `jpeg(develop(image))` of a reused scene from the scene's own frame
        (without the mower, developed with the same optics: kept per `key`) and the part of
        `image` the mower changed (`self._drawn`), bit for bit (`mowerlib.sim.optics`)."""
        if getattr(self, "_background", (None,))[0] != key:
            sensor = develop(self._scene[2], light, optics)
            self._background = (key, sensor, jpeg(sensor, optics.quality))
        _, sensor, decoded = self._background
        box = self._changed_box()
        if box is None:  # nothing of the mower in view
            return decoded.copy()
        changed, pixels = develop_box(image, light, optics, box)
        return jpeg_box(sensor, decoded, optics.quality, changed, pixels)

    # ------------------------------------------------------------------ one frame
    def render(self, pose, rng: np.random.Generator) -> RenderedFrame:
        s = self.style
        pose = np.asarray(pose, dtype=float).reshape(3)
        key = (rng.bit_generator.state, s)  # the same generator state: the same scene (a trial's)
        reused = getattr(self, "_scene", (None,))[0] == key
        if reused:  # ground to distractors don't see the pose
            geometry, image, light, rng.bit_generator.state = self._scene[1:]
            image = image.copy()
        else:
            geometry = self._jittered_geometry(rng)
            image = self._ground(geometry, rng)
            light = draw_light(rng, s.daylight)
            if light.shadow_strength > 0 and rng.random() < s.shadow_probability:  # tree, fence
                mask = np.zeros(image.shape[:2], np.float32)
                n = int(rng.integers(4, 9))
                pts = rng.uniform([0, 0], [self.width, self.height], size=(n, 2))
                hull = cv2.convexHull(pts.astype(np.float32)).astype(np.int32)
                cv2.fillPoly(mask, [hull], 1.0)
                mask = cv2.GaussianBlur(mask, (0, 0), rng.uniform(2, 8))
                image *= (1 - light.shadow_strength * rng.uniform(0.25, 0.55) * mask)[..., None]
            self._distractors(image, rng)
            self._scene = (key, geometry, image.copy(), light, rng.bit_generator.state)
        # a scene seen before: note what the mower changes, and develop only that part
        self._drawn = [] if reused and self.partial_updates else None
        outlines = self._mower(image, geometry, pose, rng)

        boxes = np.full((2, 4), np.nan)
        present = np.zeros(2, bool)
        size = np.array([self.width, self.height])
        for m, uv in enumerate(outlines):
            px = (uv + 1.0) * size / 2  # continuous pixel coordinates
            lo, hi = px.min(axis=0), px.max(axis=0)
            clo, chi = np.clip(lo, 0, size), np.clip(hi, 0, size)
            full = np.prod(hi - lo)
            visible = np.prod(np.maximum(chi - clo, 0))
            if full > 0 and visible / full >= 0.5:
                boxes[m] = [clo[0], clo[1], chi[0], chi[1]]
                present[m] = True
        if present.any() and rng.random() < s.occlusion_probability:
            m = int(rng.choice(np.flatnonzero(present)))
            self._occlude(image, boxes[m], rng)
            boxes[m] = np.nan
            present[m] = False

        # lighting, optics, sensor
        optics = draw_optics(rng, s, light, image.shape, self._noise_memo)
        if self._drawn is None:
            image = jpeg(develop(image, light, optics), optics.quality)
        else:
            image = self._develop_changes(image, light, optics, (key, rng.bit_generator.state))
            self._drawn = None
        return RenderedFrame(image=image, boxes_px=boxes, present=present, geometry=geometry)
