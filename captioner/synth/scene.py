"""Table-top scenes: the table texture, wall, lighting, camera jitter and the objects' look and place.

    scene = make_scene(rng, width=320, height=240, view="ego", domain="train")

Appearance comes from one of two disjoint domains: `train` (the colours, textures and sizes a
model is trained on) and `unknown` (hues, table textures and sizes never drawn for training),
so the `unknown` split tests appearance generalisation by construction.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .objects import CONTAINERS, SceneObject, geometry

# OpenCV hue ranges (0..180) of each domain: disjoint by construction
HUES = {"train": ((0, 14), (50, 74), (100, 124)), "unknown": ((22, 40), (80, 94), (135, 168))}
SCALES = {"train": ((0.88, 1.12),), "unknown": ((0.62, 0.76), (1.26, 1.4))}
ASPECTS = {"train": ((0.9, 1.1),), "unknown": ((0.74, 0.84), (1.2, 1.3))}
TEXTURES = {"train": ("wood", "plain", "cloth"), "unknown": ("tiles", "marble", "dots")}
GLASS_TINTS = {"train": ((232, 236, 220), (225, 230, 225)), "unknown": ((190, 215, 245), (230, 200, 235))}


def _pick_range(rng: np.random.Generator, ranges) -> float:
    lo, hi = ranges[int(rng.integers(len(ranges)))]
    return float(rng.uniform(lo, hi))


def hsv_bgr(h: float, s: float, v: float) -> tuple[int, int, int]:
    px = np.array([[[h % 180, s, v]]], np.uint8)
    b, g, r = cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


@dataclass
class Scene:
    width: int
    height: int
    view: str  # "ego" (camera over the table, hand from the bottom) | "third" (robot side view)
    domain: str
    horizon: float  # y where the table meets the wall, pixels
    texture: str
    table: tuple[int, int, int]
    wall: tuple[int, int, int]
    light: float  # -1..1, where the light comes from horizontally
    brightness: float
    jitter: float  # camera shake amplitude, pixels
    jitter_phase: np.ndarray = field(default_factory=lambda: np.zeros(6))
    pad: int = 0
    objects: list[SceneObject] = field(default_factory=list)

    @property
    def unit(self) -> float:
        """Pixels per 1/100 of the image height: the length unit of manipulators."""
        return self.height / 100.0

    def camera_offset(self, frame: int) -> tuple[int, int]:
        """Integer camera shake at a frame: smooth, deterministic, a sum of slow sinusoids."""
        if self.jitter <= 0:
            return 0, 0
        t = frame / 30.0
        ph = self.jitter_phase
        dx = np.sin(t * 1.3 + ph[0]) * 0.6 + np.sin(t * 3.1 + ph[1]) * 0.3 + np.sin(t * 7.7 + ph[2]) * 0.1
        dy = np.sin(t * 1.1 + ph[3]) * 0.6 + np.sin(t * 2.7 + ph[4]) * 0.3 + np.sin(t * 6.9 + ph[5]) * 0.1
        return int(round(dx * self.jitter)), int(round(dy * self.jitter))

    def perspective(self, y: float) -> float:
        """Size factor of an object standing at image row y (nearer the camera: larger)."""
        depth = (y - self.horizon) / max(self.height - self.horizon, 1.0)
        return 0.7 + 0.5 * float(np.clip(depth, 0, 1))


def make_scene(rng: np.random.Generator, width: int, height: int, view: str, domain: str) -> Scene:
    horizon = height * (rng.uniform(0.08, 0.2) if view == "ego" else rng.uniform(0.3, 0.42))
    tex = TEXTURES[domain][int(rng.integers(3))]
    hue = _pick_range(rng, HUES[domain])
    table = hsv_bgr(hue, rng.uniform(40, 150), rng.uniform(110, 200))
    wall = hsv_bgr(rng.uniform(0, 180), rng.uniform(10, 60), rng.uniform(150, 230))
    jitter = height * (rng.uniform(0.006, 0.02) if view == "ego" else rng.uniform(0.0, 0.004))
    return Scene(width, height, view, domain, horizon, tex, table, wall, float(rng.uniform(-1, 1)),
                 float(rng.uniform(0.8, 1.15)), jitter, rng.uniform(0, 2 * np.pi, 6),
                 pad=int(np.ceil(jitter)) + 2)


def object_look(rng: np.random.Generator, token: str, domain: str) -> tuple[tuple, tuple]:
    """Body and accent colours of an object of class `token` in an appearance domain."""
    _, material, _ = CONTAINERS[token]
    hue = _pick_range(rng, HUES[domain])
    accent = hsv_bgr(_pick_range(rng, HUES[domain]), rng.uniform(150, 240), rng.uniform(120, 230))
    tints = GLASS_TINTS[domain]
    if material == "glass":
        body = tints[int(rng.integers(len(tints)))]
    elif material == "oil":
        body = (120, 210, 225) if domain == "train" else (160, 225, 180)
    elif material == "plastic":
        body = hsv_bgr(hue, rng.uniform(90, 170), rng.uniform(170, 240))
    elif material == "paper":
        body = (236, 240, 242) if rng.random() < 0.5 else hsv_bgr(15, 90, 200)
        if domain == "unknown":
            body = hsv_bgr(hue, rng.uniform(40, 90), rng.uniform(200, 240))
    elif material == "centric":
        body = hsv_bgr(hue, rng.uniform(0, 60), rng.uniform(205, 245))
    elif material == "iron":
        v = rng.uniform(40, 75)
        body = (int(v), int(v), int(v + 4)) if domain == "train" else hsv_bgr(hue, 90, v + 20)
    elif material == "tin":
        body = (200, 202, 205) if domain == "train" else hsv_bgr(hue, 60, 210)
    else:  # hard plastic, cardboard, bag: opaque and coloured
        body = hsv_bgr(hue, rng.uniform(110, 230), rng.uniform(110, 230))
    return body, accent


def place_objects(rng: np.random.Generator, scene: Scene, tokens: list[str], fills: list[tuple[str | None, float]],
                  looks: list[tuple[tuple, tuple]] | None = None) -> list[SceneObject]:
    """Stand the objects on the table in distinct slots, left to right in random order."""
    w, h = scene.width, scene.height
    n = len(tokens)
    order = rng.permutation(n)
    slots = np.linspace(0.14, 0.86, n) if n > 1 else np.array([rng.uniform(0.3, 0.7)])
    span = 0.72 / max(n - 1, 1)
    objs = []
    table_h = h - scene.horizon
    for k, i in enumerate(order):
        token = tokens[i]
        shape, material, rel_h = CONTAINERS[token]
        x = (slots[k] + rng.uniform(-0.2, 0.2) * span) * w
        y = scene.horizon + table_h * rng.uniform(0.45, 0.72 if scene.view == "ego" else 0.62)
        size = _pick_range(rng, SCALES[scene.domain])
        aspect = _pick_range(rng, ASPECTS[scene.domain])
        height = rel_h * h * size * scene.perspective(y) * (1.35 if scene.view == "ego" else 1.0)
        geom = geometry(shape, aspect)
        half = max(float(np.abs(np.concatenate([geom.body, *geom.parts])[:, 0]).max()) * height, 1.0)
        x = float(np.clip(x, half + 0.02 * w, w - half - 0.02 * w)) if 2 * half < 0.96 * w else w / 2
        body, accent = looks[i] if looks else object_look(rng, token, scene.domain)
        sub, fill = fills[i]
        objs.append(SceneObject(int(i), token, shape, material, float(height), geom,
                                body, accent, float(x), float(y), sub, fill))
    objs.sort(key=lambda o: o.ident)
    return objs


def table_image(scene: Scene, seed: int) -> np.ndarray:
    """The padded background (wall, textured table, lighting), drawn once per video."""
    rng = np.random.default_rng(seed)
    p = scene.pad
    hh, ww = scene.height + 2 * p, scene.width + 2 * p
    yy, xx = np.mgrid[0:hh, 0:ww].astype(np.float32)
    hz = scene.horizon + p
    img = np.empty((hh, ww, 3), np.float32)
    img[:] = np.array(scene.table, np.float32)
    tex = scene.texture
    t = np.zeros((hh, ww), np.float32)
    if tex == "wood":
        f = rng.uniform(0.05, 0.12) * 240 / scene.height
        t = 0.10 * np.sin(yy * f * 3 + 2.5 * np.sin(xx * 0.02 + yy * 0.01)) + 0.05 * np.sin(yy * f * 11)
    elif tex == "plain":
        t = np.zeros_like(yy)
    elif tex == "cloth":
        per = scene.height / rng.uniform(25, 45)
        t = 0.06 * np.sign(np.sin((xx + yy) * np.pi / per)) + 0.04 * np.sign(np.sin((xx - yy) * np.pi / per))
    elif tex == "tiles":
        per = scene.height / rng.uniform(6, 12)
        t = 0.12 * np.sign(np.sin(xx * np.pi / per) * np.sin(yy * np.pi / per))
    elif tex == "marble":
        # pale stone with thin dark veins (nothing like the training wood grain)
        k = 240 / scene.height
        img[:] = img * 0.35 + 255 * 0.6
        phase = xx * 0.045 * k + 2.5 * np.sin(yy * 0.05 * k) + 1.5 * np.sin((xx - yy) * 0.02 * k)
        t = -0.35 * (np.abs(np.sin(phase)) < 0.06)
    elif tex == "dots":
        per = scene.height / rng.uniform(10, 18)
        d = np.hypot((xx % per) - per / 2, (yy % per) - per / 2)
        t = np.where(d < per * 0.18, -0.18, 0.0).astype(np.float32)
    noise = rng.normal(0, 0.025, (hh // 4 + 1, ww // 4 + 1)).astype(np.float32)
    noise = cv2.resize(noise, (ww, hh), interpolation=cv2.INTER_LINEAR)
    img *= (1.0 + t + noise)[..., None]
    wall = yy < hz
    img[wall] = np.array(scene.wall, np.float32) * (0.9 + 0.1 * (yy[wall] / max(hz, 1)))[:, None]
    # table edge line
    edge = (yy >= hz) & (yy < hz + max(1.0, scene.height * 0.01))
    img[edge] *= 0.7
    # lighting: a horizontal gradient from the light side plus a vignette
    light = scene.brightness * (1.0 + 0.18 * scene.light * (xx / ww - 0.5) * 2)
    vign = 1.0 - 0.25 * (((xx - ww / 2) / ww) ** 2 + ((yy - hh / 2) / hh) ** 2)
    img *= (light * vign)[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def draw_shadow(img: np.ndarray, x: float, y: float, rx: float, ry: float, strength: float = 0.35) -> None:
    """A soft dark ellipse on the table under an object (blended inside its bounding box only)."""
    h, w = img.shape[:2]
    x0, x1 = int(max(x - rx - 2, 0)), int(min(x + rx + 3, w))
    y0, y1 = int(max(y - ry - 2, 0)), int(min(y + ry + 3, h))
    if x1 <= x0 or y1 <= y0 or rx < 1 or ry < 0.5:
        return
    roi = img[y0:y1, x0:x1]
    over = roi.copy()
    cv2.ellipse(over, (int((x - x0) * 8), int((y - y0) * 8)), (int(rx * 8), int(ry * 8)), 0, 0, 360, (0, 0, 0),
                -1, cv2.LINE_AA, 3)
    cv2.addWeighted(over, strength, roi, 1 - strength, 0, dst=roi)
