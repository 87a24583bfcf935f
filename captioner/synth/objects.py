"""The vocabulary's objects: one shape per class, a material look, contents, and their drawing.

    draw_object(img, obj, pose)  # -> the object's box (x0, y0, x1, y1) in pixels

Shapes live in a local frame (origin at the bottom centre, y up is negative, one unit = the
object's height in pixels) so that a tilt, a scale and a move are one affine map per frame.
Colours are BGR (OpenCV order).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

SHIFT = 3  # sub-pixel bits for cv2 drawing: smooth motion at small sizes
ONE = 1 << SHIFT

# token -> (shape, material, height in units of the image height)
CONTAINERS: dict[str, tuple[str, str, float]] = {
    "glass_cup": ("cup", "glass", 0.13),
    "paper_cup": ("cup", "paper", 0.13),
    "blender_cup": ("blender", "glass", 0.20),
    "glass_mug": ("mug", "glass", 0.12),
    "centric_mug": ("mug", "centric", 0.12),
    "centric_bowl": ("bowl", "centric", 0.08),
    "glass_water_kettle": ("kettle", "glass", 0.16),
    "hard_water_kettle": ("kettle", "hard", 0.16),
    "hard_bottle": ("bottle", "hard", 0.20),
    "plastic_bottle": ("bottle", "plastic", 0.20),
    "oil_bottle": ("bottle", "oil", 0.22),
    "iron_pot": ("pot", "iron", 0.11),
    "iron_pan": ("pan", "iron", 0.05),
    "cereal_box": ("box", "cardboard", 0.22),
    "pasta_box": ("box", "cardboard", 0.17),
    "rice_bag": ("bag", "bag", 0.17),
    "milk_can": ("can", "tin", 0.15),
}

# substance -> (BGR colour, granular?, hot?)
SUBSTANCES: dict[str, tuple[tuple[int, int, int], bool, bool]] = {
    "cold_water": ((235, 200, 150), False, False),
    "hot_water": ((225, 185, 140), False, True),
    "cold_milk": ((245, 248, 250), False, False),
    "hot_milk": ((225, 240, 250), False, True),
    "cold_oil": ((40, 190, 230), False, False),
    "beverage": ((30, 80, 160), False, False),
    "cereal_flake": ((70, 150, 215), True, False),
    "rice": ((225, 235, 240), True, False),
    "pasta": ((90, 200, 240), True, False),
}

# which substances each container can hold (and so pour); the first ones are the likely ones
CAN_HOLD: dict[str, tuple[str, ...]] = {
    "glass_cup": ("cold_water", "cold_milk", "beverage", "hot_water"),
    "paper_cup": ("hot_water", "beverage", "hot_milk"),
    "blender_cup": ("cold_milk", "beverage"),
    "glass_mug": ("hot_milk", "hot_water", "beverage"),
    "centric_mug": ("hot_water", "hot_milk", "beverage"),
    "centric_bowl": ("cold_milk", "cereal_flake", "rice"),
    "glass_water_kettle": ("cold_water", "hot_water"),
    "hard_water_kettle": ("hot_water", "cold_water"),
    "hard_bottle": ("cold_water", "beverage"),
    "plastic_bottle": ("cold_water", "beverage"),
    "oil_bottle": ("cold_oil",),
    "iron_pot": ("hot_water", "pasta", "rice"),
    "iron_pan": ("cold_oil",),
    "cereal_box": ("cereal_flake",),
    "pasta_box": ("pasta",),
    "rice_bag": ("rice",),
    "milk_can": ("cold_milk",),
}

# where each substance may be poured
DESTINATIONS: dict[str, tuple[str, ...]] = {
    "cold_water": ("glass_cup", "glass_mug", "paper_cup", "iron_pot", "centric_bowl"),
    "hot_water": ("centric_mug", "paper_cup", "glass_mug", "iron_pot", "glass_cup"),
    "cold_milk": ("centric_bowl", "glass_cup", "centric_mug", "glass_mug"),
    "hot_milk": ("centric_mug", "glass_mug", "paper_cup"),
    "cold_oil": ("iron_pan", "iron_pot"),
    "beverage": ("glass_cup", "paper_cup", "glass_mug", "centric_mug"),
    "cereal_flake": ("centric_bowl",),
    "rice": ("iron_pot", "centric_bowl"),
    "pasta": ("iron_pot", "centric_bowl"),
}

OBJECT_TOKENS = tuple(sorted(set(CONTAINERS) | set(SUBSTANCES)))
TRANSPARENT = {"glass", "plastic", "oil"}
OPEN_TOP = {"cup", "mug", "bowl", "pot", "pan", "blender"}  # contents seen from above


def _ellipse(cx: float, cy: float, rx: float, ry: float, a0: float, a1: float, n: int) -> np.ndarray:
    t = np.linspace(np.radians(a0), np.radians(a1), n)
    return np.stack([cx + rx * np.cos(t), cy + ry * np.sin(t)], 1)


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


@dataclass
class Geometry:
    """Local polygons of one shape (unit height, origin at the bottom centre, y up negative)."""

    body: np.ndarray  # outer silhouette
    interior: np.ndarray  # where contents can be (a convex polygon)
    parts: list[np.ndarray] = field(default_factory=list)  # handles, spouts, lids (same colour, darker)
    caps: list[np.ndarray] = field(default_factory=list)  # caps, bases, labels (accent colour)
    mouth: tuple[float, float] = (0.0, -1.0)  # where a pour leaves, for a tilt towards +x
    rim: tuple[float, float, float] | None = None  # (cy, rx, ry) of the open top, for OPEN_TOP
    grasp: tuple[float, float] = (0.0, -0.5)  # where a hand holds it, on its -x side
    # caches kept on the geometry itself (never keyed by id(): ids are reused after garbage collection)
    packs: dict = field(default_factory=dict, repr=False, compare=False)
    contents: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def width(self) -> float:
        return float(self.body[:, 0].max() - self.body[:, 0].min())


def geometry(shape: str, aspect: float = 1.0) -> Geometry:
    """The local geometry of a shape; `aspect` widens (>1) or narrows it (appearance variant)."""
    a = aspect
    if shape == "cup":
        body = np.array([[-0.28 * a, 0], [0.28 * a, 0], [0.36 * a, -1], [-0.36 * a, -1]])
        inner = np.array([[-0.24 * a, -0.06], [0.24 * a, -0.06], [0.32 * a, -0.97], [-0.32 * a, -0.97]])
        g = Geometry(body, inner, mouth=(0.36 * a, -1), rim=(-1, 0.36 * a, 0.07), grasp=(-0.3 * a, -0.5))
    elif shape == "blender":
        body = np.array([[-0.22 * a, -0.18], [0.22 * a, -0.18], [0.32 * a, -1], [-0.32 * a, -1]])
        inner = np.array([[-0.19 * a, -0.22], [0.19 * a, -0.22], [0.28 * a, -0.96], [-0.28 * a, -0.96]])
        base = _rect(-0.27 * a, 0, 0.27 * a, -0.2)
        handle = np.concatenate([_ellipse(-0.3 * a, -0.6, 0.16, 0.28, 90, 270, 9),
                                 _ellipse(-0.3 * a, -0.6, 0.08, 0.2, 270, 90, 9)])
        spout = np.array([[0.3 * a, -0.92], [0.44 * a, -1.02], [0.3 * a, -1.0]])
        g = Geometry(body, inner, parts=[handle, spout], caps=[base], mouth=(0.44 * a, -1.02),
                     rim=(-1, 0.32 * a, 0.06), grasp=(-0.3 * a, -0.6))
    elif shape == "mug":
        body = _rect(-0.36 * a, 0, 0.36 * a, -1)
        inner = _rect(-0.31 * a, -0.07, 0.31 * a, -0.97)
        handle = np.concatenate([_ellipse(-0.36 * a, -0.5, 0.26, 0.3, 90, 270, 11),
                                 _ellipse(-0.36 * a, -0.5, 0.13, 0.17, 270, 90, 11)])
        g = Geometry(body, inner, parts=[handle], mouth=(0.36 * a, -1), rim=(-1, 0.36 * a, 0.08),
                     grasp=(-0.5 * a, -0.5))
    elif shape == "bowl":
        body = np.concatenate([_ellipse(0, -1, 0.95 * a, 1.0, 0, 180, 15)])
        body = np.concatenate([body, [[-0.95 * a, -1], [0.95 * a, -1]]])[::-1]
        inner = np.concatenate([_ellipse(0, -1, 0.85 * a, 0.88, 0, 180, 11)])
        foot = _rect(-0.35 * a, 0, 0.35 * a, -0.1)
        g = Geometry(body, inner, caps=[foot], mouth=(0.95 * a, -1), rim=(-1, 0.95 * a, 0.22),
                     grasp=(-0.85 * a, -0.6))
    elif shape == "bottle":
        body = np.array([[-0.15 * a, 0], [0.15 * a, 0], [0.15 * a, -0.62], [0.07 * a, -0.78],
                         [0.07 * a, -0.93], [-0.07 * a, -0.93], [-0.07 * a, -0.78], [-0.15 * a, -0.62]])
        inner = np.array([[-0.12 * a, -0.03], [0.12 * a, -0.03], [0.12 * a, -0.6], [0.05 * a, -0.76],
                          [0.05 * a, -0.9], [-0.05 * a, -0.9], [-0.05 * a, -0.76], [-0.12 * a, -0.6]])
        cap = _rect(-0.08 * a, -0.9, 0.08 * a, -1)
        label = _rect(-0.15 * a, -0.22, 0.15 * a, -0.45)
        g = Geometry(body, inner, caps=[cap, label], mouth=(0.07 * a, -1), grasp=(-0.15 * a, -0.4))
    elif shape == "kettle":
        body = np.array([[-0.4 * a, 0], [0.4 * a, 0], [0.34 * a, -0.78], [0.2 * a, -0.9],
                         [-0.2 * a, -0.9], [-0.34 * a, -0.78]])
        inner = np.array([[-0.36 * a, -0.05], [0.36 * a, -0.05], [0.31 * a, -0.76], [0.18 * a, -0.86],
                          [-0.18 * a, -0.86], [-0.31 * a, -0.76]])
        spout = np.array([[0.36 * a, -0.25], [0.62 * a, -0.82], [0.56 * a, -0.85], [0.33 * a, -0.55]])
        handle = np.concatenate([_ellipse(-0.36 * a, -0.5, 0.24, 0.38, 90, 270, 11),
                                 _ellipse(-0.36 * a, -0.5, 0.12, 0.26, 270, 90, 11)])
        lid = np.concatenate([_ellipse(0, -0.9, 0.2 * a, 0.08, 180, 360, 7), [[0.05, -0.97], [0.05, -1],
                                                                           [-0.05, -1], [-0.05, -0.97]]])
        g = Geometry(body, inner, parts=[spout, handle], caps=[lid], mouth=(0.6 * a, -0.84),
                     grasp=(-0.55 * a, -0.5))
    elif shape == "pot":
        body = _rect(-0.8 * a, 0, 0.8 * a, -1)
        inner = _rect(-0.74 * a, -0.07, 0.74 * a, -0.96)
        h1 = _rect(-1.0 * a, -0.72, -0.8 * a, -0.86)
        h2 = _rect(0.8 * a, -0.72, 1.0 * a, -0.86)
        g = Geometry(body, inner, parts=[h1, h2], mouth=(0.8 * a, -1), rim=(-1, 0.8 * a, 0.18),
                     grasp=(-0.95 * a, -0.8))
    elif shape == "pan":
        body = np.array([[-1.1 * a, 0], [1.1 * a, 0], [1.3 * a, -1], [-1.3 * a, -1]])
        inner = np.array([[-1.0 * a, -0.15], [1.0 * a, -0.15], [1.2 * a, -0.95], [-1.2 * a, -0.95]])
        handle = np.array([[-1.25 * a, -0.8], [-2.6 * a, -1.0], [-2.6 * a, -1.5], [-1.25 * a, -1.0]])
        g = Geometry(body, inner, parts=[handle], mouth=(1.3 * a, -1), rim=(-1, 1.3 * a, 0.35),
                     grasp=(-2.3 * a, -1.2))
    elif shape == "box":
        body = _rect(-0.32 * a, 0, 0.32 * a, -1)
        inner = _rect(-0.29 * a, -0.02, 0.29 * a, -0.98)
        band = _rect(-0.32 * a, -0.55, 0.32 * a, -0.8)
        window = _rect(-0.18 * a, -0.15, 0.18 * a, -0.45)
        g = Geometry(body, inner, caps=[band, window], mouth=(0.32 * a, -1), grasp=(-0.32 * a, -0.5))
    elif shape == "bag":
        body = np.array([[-0.36 * a, 0], [0.36 * a, 0], [0.4 * a, -0.45], [0.3 * a, -0.85],
                         [0.34 * a, -1], [-0.34 * a, -1], [-0.3 * a, -0.85], [-0.4 * a, -0.45]])
        inner = np.array([[-0.32 * a, -0.03], [0.32 * a, -0.03], [0.36 * a, -0.45], [0.27 * a, -0.83],
                          [-0.27 * a, -0.83], [-0.36 * a, -0.45]])
        crimp = _rect(-0.34 * a, -0.88, 0.34 * a, -1)
        label = _rect(-0.25 * a, -0.25, 0.25 * a, -0.55)
        g = Geometry(body, inner, caps=[crimp, label], mouth=(0.34 * a, -1), grasp=(-0.38 * a, -0.45))
    elif shape == "can":
        body = _rect(-0.34 * a, 0, 0.34 * a, -0.9)
        inner = _rect(-0.3 * a, -0.03, 0.3 * a, -0.87)
        lid = np.array([[-0.3 * a, -0.9], [0.3 * a, -0.9], [0.2 * a, -1], [-0.2 * a, -1]])
        ring1 = _rect(-0.35 * a, -0.08, 0.35 * a, -0.13)
        ring2 = _rect(-0.35 * a, -0.72, 0.35 * a, -0.77)
        g = Geometry(body, inner, caps=[lid, ring1, ring2], mouth=(0.2 * a, -1), grasp=(-0.34 * a, -0.45))
    else:
        raise ValueError(f"unknown shape {shape!r}")
    return g


@dataclass
class SceneObject:
    """One object on the table: its class, look, contents and resting place."""

    ident: int
    token: str
    shape: str
    material: str
    height: float  # pixels
    geom: Geometry
    colour: tuple[int, int, int]  # body colour (BGR)
    accent: tuple[int, int, int]  # caps, labels, bands
    x: float  # resting bottom-centre, pixels
    y: float
    substance: str | None = None
    fill: float = 0.0  # 0..1 of the interior

    @property
    def label(self) -> str:
        return f"{self.token}#{self.ident}"


@dataclass
class Pose:
    """Where an object is this frame: bottom-centre position and tilt (radians, + tilts its mouth down to +x)."""

    x: float
    y: float
    tilt: float = 0.0
    mirror: bool = False  # mouth towards -x (the pour goes left)


def transform(obj: SceneObject, pose: Pose, pts: np.ndarray) -> np.ndarray:
    """Local points -> image points for this pose (rotation about the bottom centre)."""
    s = obj.height
    local = pts * s
    if pose.mirror:
        local = local * np.array([-1.0, 1.0])
    a = pose.tilt if not pose.mirror else -pose.tilt
    c, si = np.cos(a), np.sin(a)
    rot = np.array([[c, -si], [si, c]])
    return local @ rot.T + np.array([pose.x, pose.y])


def _poly(img: np.ndarray, pts: np.ndarray, colour) -> None:
    cv2.fillPoly(img, [np.round(pts * ONE).astype(np.int32)], colour, cv2.LINE_AA, SHIFT)


def _outline(img: np.ndarray, pts: np.ndarray, colour, width: int = 1) -> None:
    cv2.polylines(img, [np.round(pts * ONE).astype(np.int32)], True, colour, width, cv2.LINE_AA, SHIFT)


def clip_below(poly, level: float) -> list[tuple[float, float]]:
    """The part of a polygon below the horizontal line y = level (image y grows downwards).

    Plain Python on purpose: for the ten-odd vertices of a container this beats numpy by far.
    """
    out = []
    n = len(poly)
    for i in range(n):
        px, py = poly[i]
        qx, qy = poly[(i + 1) % n]
        pin, qin = py >= level, qy >= level
        if pin:
            out.append((px, py))
        if pin != qin:
            t = (level - py) / (qy - py)
            out.append((px + t * (qx - px), level))
    return out


def area(poly) -> float:
    n = len(poly)
    if n < 3:
        return 0.0
    s = 0.0
    for i in range(n):
        x0, y0 = poly[i - 1]
        x1, y1 = poly[i]
        s += x0 * y1 - x1 * y0
    return 0.5 * abs(s)


def contents_polygon(interior: np.ndarray, fill: float) -> np.ndarray:
    """The liquid inside a (tilted) interior: the surface stays level, the area is `fill` of the interior."""
    if fill <= 0.005:
        return np.zeros((0, 2))
    poly = [(float(x), float(y)) for x, y in interior]
    target = min(fill, 1.0) * area(poly)
    ys = [p[1] for p in poly]
    lo, hi = min(ys), max(ys)
    for _ in range(12):  # bisection on the surface height
        mid = 0.5 * (lo + hi)
        if area(clip_below(poly, mid)) > target:
            lo = mid
        else:
            hi = mid
    out = clip_below(poly, 0.5 * (lo + hi))
    return np.array(out) if len(out) >= 3 else np.zeros((0, 2))


def _shade(colour, k: float) -> tuple[int, int, int]:
    return tuple(int(max(0, min(255, c * k))) for c in colour)


def _blend_poly(img: np.ndarray, pts: np.ndarray, colour, alpha: float) -> None:
    """A translucent polygon: blend only inside its bounding box (cheap at any image size)."""
    h, w = img.shape[:2]
    x0, y0 = np.floor(pts.min(0)).astype(int) - 1
    x1, y1 = np.ceil(pts.max(0)).astype(int) + 2
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 <= x0 or y1 <= y0:
        return
    roi = img[y0:y1, x0:x1]
    over = roi.copy()
    _poly(over, pts - np.array([x0, y0]), colour)
    cv2.addWeighted(over, alpha, roi, 1 - alpha, 0, dst=roi)


def _pack(g: Geometry, side: int) -> tuple[np.ndarray, list[tuple[str, int, int]]]:
    """Every local polygon a draw needs, stacked, so a draw transforms them in one product."""
    w = g.width / 2
    hw = -w * side  # glass highlights on the lit side
    pieces: list[tuple[str, np.ndarray]] = [("body", g.body)]
    pieces += [("part", p) for p in g.parts]
    pieces += [("cap", p) for p in g.caps]
    # the shaded side and the shine are slices of the silhouette itself, so they never stick out of it
    pieces.append(("shade", _slice_x(g.body, side * w * 0.55, side * 2 * w)))
    pieces.append(("shine", _slice_x(g.body, -side * w * 0.45, -side * w * 0.3)))
    pieces.append(("streak", np.array([[hw * 0.45, -0.2], [hw * 0.45, -0.75]])))
    pieces.append(("streak", np.array([[hw * 0.3, -0.2], [hw * 0.3, -0.5]])))
    pieces.append(("rim", np.array([[0.0, g.rim[0] if g.rim else -1.0]])))
    pts, index, k = [], [], 0
    for name, p in pieces:
        pts.append(p)
        index.append((name, k, k + len(p)))
        k += len(p)
    return np.concatenate(pts).astype(float), index


def _slice_x(poly: np.ndarray, a: float, b: float) -> np.ndarray:
    """The part of a polygon between the vertical lines x = a and x = b (a degenerate one if none)."""
    lo, hi = min(a, b), max(a, b)
    # clip_below keeps y >= level: feed it (y'=x) to keep x >= lo, then (y'=-x) to keep x <= hi
    part = [(y, x) for x, y in clip_below([(y, x) for x, y in poly], lo)]
    part = [(-v, u) for u, v in clip_below([(y, -x) for x, y in part], -hi)]
    return np.array(part, float) if len(part) >= 3 else np.zeros((3, 2))


def draw_object(img: np.ndarray, obj: SceneObject, pose: Pose, light: float = 1.0) -> tuple[float, float, float, float]:
    """Draw one object in its pose; returns its box (x0, y0, x1, y1), unclipped, in pixels.

    `light` (-1..1) is the horizontal light direction: which side gets the highlight.
    """
    g = obj.geom
    side = -1 if light > 0 else 1
    if side not in g.packs:
        g.packs[side] = _pack(g, side)
    local, index = g.packs[side]
    world = transform(obj, pose, local)
    ipts = np.rint(world * ONE).astype(np.int32)
    polys: dict[str, list[np.ndarray]] = {}
    for name, a, b in index:
        polys.setdefault(name, []).append(ipts[a:b])
    body = polys["body"][0]
    parts = polys.get("part", [])
    caps = polys.get("cap", [])
    mat = obj.material
    dark = _shade(obj.colour, 0.6)
    aa = cv2.LINE_AA
    sub_colour = SUBSTANCES[obj.substance][0] if obj.substance else None
    contents = None
    if obj.substance and obj.fill > 0 and (mat in TRANSPARENT):
        ckey = (round(pose.tilt, 4), pose.mirror, round(obj.fill, 4), obj.height)
        cache = g.contents
        rel = cache.get(ckey)
        if rel is None:
            # from the rounded key, so a cache hit and a fresh computation give the same pixels
            rel = contents_polygon(transform(obj, Pose(0.0, 0.0, ckey[0], pose.mirror), g.interior), ckey[2])
            if len(cache) > 256:
                cache.clear()
            cache[ckey] = rel
        if len(rel):
            contents = rel + np.array([pose.x, pose.y])
    if mat in TRANSPARENT:
        alpha = 0.28 if mat == "glass" else 0.45
        for p in parts:
            _blend_int(img, [p], obj.colour, 0.55)
        _blend_int(img, [body], obj.colour, alpha)
        if contents is not None:
            cv2.fillPoly(img, [np.rint(contents * ONE).astype(np.int32)], sub_colour, aa, SHIFT)
            top = contents[contents[:, 1] <= contents[:, 1].min() + 0.5]
            if len(top) >= 2:
                cv2.line(img, _ipt(top[0]), _ipt(top[-1]), _shade(sub_colour, 0.8), 1, aa, SHIFT)
        cv2.polylines(img, [body], True, dark, 1, aa, SHIFT)
        for st in polys["streak"]:
            cv2.line(img, tuple(st[0]), tuple(st[1]), (250, 250, 250), 1, aa, SHIFT)
    else:
        cv2.fillPoly(img, parts, dark if mat != "iron" else (30, 30, 32), aa, SHIFT) if parts else None
        cv2.fillPoly(img, [body], obj.colour, aa, SHIFT)
        _blend_int(img, polys["shade"], (0, 0, 0), 0.22)
        if mat in ("iron", "centric", "hard", "tin"):
            _blend_int(img, polys["shine"], (255, 255, 255), 0.45 if mat != "iron" else 0.3)
        cv2.polylines(img, [body], True, dark, 1, aa, SHIFT)
    if caps:
        cv2.fillPoly(img, caps, obj.accent, aa, SHIFT)
    if mat == "cardboard" and obj.token == "pasta_box":
        cv2.fillPoly(img, [caps[1]], SUBSTANCES["pasta"][0], aa, SHIFT)  # the window shows the pasta
    if g.rim is not None and abs(pose.tilt) < 0.35:
        _, rx, ry = g.rim
        c = tuple(polys["rim"][0][0])
        s = obj.height
        ax = (max(1, int(rx * s * ONE)), max(1, int(ry * s * ONE)))
        ang = float(np.degrees(pose.tilt))
        cv2.ellipse(img, c, ax, ang, 0, 360, _shade(obj.colour, 0.45), -1, aa, SHIFT)
        if obj.substance and obj.fill > 0.02:
            k = 0.45 + 0.5 * min(obj.fill, 1.0)  # fuller: the surface reaches nearer the rim
            cv2.ellipse(img, c, (max(1, int(ax[0] * k)), max(1, int(ax[1] * k))), ang, 0, 360, sub_colour, -1, aa,
                        SHIFT)
        cv2.ellipse(img, c, ax, ang, 0, 360, dark, 1, aa, SHIFT)
    n_geo = index[-4][1]  # body, parts and caps come first in the pack
    x0, y0 = world[:n_geo].min(0)
    x1, y1 = world[:n_geo].max(0)
    return float(x0), float(y0), float(x1), float(y1)


def _ipt(p) -> tuple[int, int]:
    return int(round(p[0] * ONE)), int(round(p[1] * ONE))


def _blend_int(img: np.ndarray, polys: list[np.ndarray], colour, alpha: float) -> None:
    """Translucent polygons (sub-pixel int coordinates): blend only inside their bounding box."""
    h, w = img.shape[:2]
    allp = np.concatenate(polys)
    x0, y0 = (allp.min(0) >> SHIFT) - 1
    x1, y1 = (allp.max(0) >> SHIFT) + 2
    x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1), w), min(int(y1), h)
    if x1 <= x0 or y1 <= y0:
        return
    roi = img[y0:y1, x0:x1]
    over = roi.copy()
    cv2.fillPoly(over, [p - np.array([x0 << SHIFT, y0 << SHIFT], np.int32) for p in polys], colour, cv2.LINE_AA,
                 SHIFT)
    cv2.addWeighted(over, alpha, roi, 1 - alpha, 0, dst=roi)


def mouth_point(obj: SceneObject, pose: Pose) -> np.ndarray:
    return transform(obj, pose, np.array([obj.geom.mouth]))[0]


def grasp_offset(obj: SceneObject, pose: Pose) -> np.ndarray:
    """Image position of the grasp point for this pose."""
    return transform(obj, pose, np.array([obj.geom.grasp]))[0]


def top_centre(obj: SceneObject) -> np.ndarray:
    """Where a pour into this object lands (its opening, at rest)."""
    rim = obj.geom.rim
    cy = rim[0] if rim else -1.0
    return np.array([obj.x, obj.y + cy * obj.height])
