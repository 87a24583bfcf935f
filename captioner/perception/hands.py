"""Human hands in real frames: MediaPipe's palm detector and hand-landmark network (bundled, Apache-2.0).

    finder = load_hand_finder()
    hands = finder(frame_rgb)        # [Hand(box, presence, skin), ...], most confident first
    human = any(h.confident for h in hands)

The two networks are the `.tflite` files of the last MediaPipe release that shipped them in its wheel
(0.10.21; `captioner/perception/models/README.md` says where each comes from), run by LiteRT
(`ai-edge-litert`), so nothing is downloaded and MediaPipe itself (which pins numpy < 2) is not needed.
As in MediaPipe's own pipeline, the palm detector proposes palms on the whole frame letterboxed to
192 x 192; each proposal is cropped upright (rotated so the wrist-to-middle-finger axis points up) at
2.6 times the palm's size, and the landmark network's hand-presence score says whether a hand is
really there. A wide frame is also searched in square tiles, since a hand a few per cent of a
1280 x 720 frame is a handful of pixels at 192. A robot hand (a dexterous multi-finger one) can fool
the presence score, but its fingers are not skin-coloured: the colour is read at the 21 landmarks the
network puts on the hand itself (not in the palm's box, where a held object shows), and a hand counts
as confident only when the presence score and the skin share at its landmarks both pass.
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import as_file, files

import numpy as np

from rsk.errors import CheckpointError

PALM_MODEL = "palm_detection_full.tflite"
LANDMARK_MODEL = "hand_landmark_full.tflite"
PALM_SIZE = 192
LANDMARK_SIZE = 224
PRESENCE = 0.5    # MediaPipe's own default minimum hand-presence confidence
PALM_SCORE = 0.5  # and minimum palm-detection confidence
SKIN = 0.5        # share of the 21 landmarks on skin colours a confident hand needs (most of the hand)
CROP_SCALE = 2.6  # MediaPipe's palm-to-hand crop scale


@dataclass(frozen=True)
class Hand:
    """A proposed hand: box (x0, y0, x1, y1) in fractions of the frame, the palm detector's score,
    the landmark network's hand-presence score and the share of skin-coloured pixels in the palm."""

    box: tuple[float, float, float, float]
    palm: float
    presence: float
    skin: float

    @property
    def confident(self) -> bool:
        return self.presence >= PRESENCE and self.skin >= SKIN

    @property
    def score(self) -> float:
        """Presence, counted only where the palm has skin colours (0 otherwise)."""
        return self.presence if self.skin >= SKIN else 0.0


def skin_mask(image: np.ndarray) -> np.ndarray:
    """Pixels of an RGB image inside the classic YCrCb skin cluster (Chai and Ngan, 1999:
    133 <= Cr <= 173, 77 <= Cb <= 127), which holds for skin of every tone under white light."""
    import cv2

    ycc = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2YCrCb)
    cr, cb = ycc[..., 1], ycc[..., 2]
    return (cr >= 133) & (cr <= 173) & (cb >= 77) & (cb <= 127)


def skin_at(image: np.ndarray, points: np.ndarray, radius: int = 2) -> float:
    """Share of `points` (N, 2 pixel x, y) whose (2r+1)-pixel neighbourhood is mostly skin-coloured."""
    if len(points) == 0:
        return 0.0
    mask = skin_mask(image)
    h, w = mask.shape
    hits = 0
    for x, y in np.asarray(points, np.float64):
        xi, yi = int(round(x)), int(round(y))
        patch = mask[max(0, yi - radius):min(h, yi + radius + 1), max(0, xi - radius):min(w, xi + radius + 1)]
        hits += bool(patch.size and patch.mean() >= 0.5)
    return hits / len(points)


def tile_starts(length: int, side: int) -> list[int]:
    """Offsets of the fewest square tiles of `side` along a frame side of `length` in which neighbours
    overlap by at least half a tile, evenly spread: every hand up to half a tile across lies whole in one
    (a 4:3 frame gets two tiles, a 16:9 one three)."""
    if length <= side:
        return [0]
    n = 1 + math.ceil((length - side) / (side / 2))
    return sorted({round(i * (length - side) / (n - 1)) for i in range(n)})


def _anchors() -> np.ndarray:
    """The palm detector's 2016 SSD anchor centres: 24 x 24 cells x 2 at stride 8, 12 x 12 x 6 at 16."""
    out = []
    for stride, per_cell in ((8, 2), (16, 6)):
        grid = PALM_SIZE // stride
        ys, xs = np.mgrid[0:grid, 0:grid]
        centres = np.stack([(xs + 0.5) / grid, (ys + 0.5) / grid], -1).reshape(-1, 2)
        out.append(np.repeat(centres, per_cell, axis=0))
    return np.concatenate(out).astype(np.float32)


class HandFinder:
    """Palm detector + hand-presence check on RGB uint8 frames (any size)."""

    def __init__(self, palm_model: str = PALM_MODEL, landmark_model: str = LANDMARK_MODEL, threads: int = 1,
                 max_hands: int = 4):
        try:
            from ai_edge_litert.interpreter import Interpreter
        except ModuleNotFoundError:
            raise CheckpointError("the hand detector needs LiteRT: `pip install ai-edge-litert`") from None
        self.palm = self._interpreter(Interpreter, palm_model, threads)
        self.landmark = self._interpreter(Interpreter, landmark_model, threads)
        self.anchors = _anchors()
        self.max_hands = max_hands
        self.frames_seen = 0

    @staticmethod
    def _interpreter(Interpreter, name: str, threads: int):
        with as_file(files("rsk.captioner.perception") / "models" / name) as path:
            if not path.is_file():
                raise CheckpointError(f"{path}: bundled hand model missing; reinstall rsk")
            with _quiet_stderr():  # LiteRT's C++ runtime announces its XNNPACK delegate on fd 2
                interp = Interpreter(model_path=str(path), num_threads=threads)
                interp.allocate_tensors()
        return interp

    def __call__(self, image: np.ndarray, tiles: bool = True) -> list[Hand]:
        """Hands in a frame, most confident first; `tiles` also searches square tiles of a wide frame."""
        self.frames_seen += 1
        h, w = image.shape[:2]
        views = [(0, 0, image)]
        side = min(h, w)
        if tiles and max(h, w) > 1.25 * side:
            starts = tile_starts(max(h, w), side)
            for s in starts:
                x, y = (s, 0) if w > h else (0, s)
                views.append((x, y, np.ascontiguousarray(image[y:y + side, x:x + side])))
        found: list[Hand] = []
        for x, y, view in views:
            for palm, box, keypoints, size in self._palms(view):
                presence, skin = self._presence(view, keypoints, box, size)
                vh, vw = view.shape[:2]
                frame_box = ((box[0] * vw + x) / w, (box[1] * vh + y) / h, (box[2] * vw + x) / w, (box[3] * vh + y) / h)
                found.append(Hand(tuple(float(v) for v in frame_box), palm, presence, skin))
        found.sort(key=lambda hand: -hand.score)
        return found

    def _palms(self, image: np.ndarray):
        """(score, box in fractions of `image`, 7 keypoints in pixels, palm size in pixels) per palm."""
        import cv2

        h, w = image.shape[:2]
        side = max(h, w)
        canvas = np.zeros((side, side, 3), np.uint8)
        oy, ox = (side - h) // 2, (side - w) // 2
        canvas[oy:oy + h, ox:ox + w] = image
        x = (cv2.resize(canvas, (PALM_SIZE, PALM_SIZE), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0)[None]
        self.palm.set_tensor(self.palm.get_input_details()[0]["index"], x)
        self.palm.invoke()
        outs = self.palm.get_output_details()
        reg = self.palm.get_tensor(outs[0]["index"])[0]  # (2016, 18): box (cx, cy, w, h) + 7 keypoints
        scores = 1.0 / (1.0 + np.exp(-np.clip(self.palm.get_tensor(outs[1]["index"])[0, :, 0], -80, 80)))
        order = np.argsort(-scores)
        taken: list[tuple] = []
        for i in order:
            if scores[i] < PALM_SCORE or len(taken) >= self.max_hands:
                break
            cx, cy = reg[i, 0] / PALM_SIZE + self.anchors[i, 0], reg[i, 1] / PALM_SIZE + self.anchors[i, 1]
            bw, bh = reg[i, 2] / PALM_SIZE, reg[i, 3] / PALM_SIZE
            if any(abs(cx - t[0]) < (bw + t[2]) / 4 and abs(cy - t[1]) < (bh + t[3]) / 4 for t in taken):
                continue  # the same palm from a neighbouring anchor
            keypoints = (reg[i, 4:].reshape(7, 2) / PALM_SIZE + self.anchors[i]) * side - [ox, oy]
            box = ((cx - bw / 2) * side - ox, (cy - bh / 2) * side - oy, (cx + bw / 2) * side - ox, (cy + bh / 2) * side - oy)
            taken.append((cx, cy, bw, bh, float(scores[i]), (box[0] / w, box[1] / h, box[2] / w, box[3] / h),
                          keypoints, max(bw, bh) * side))
        return [(t[4], t[5], t[6], t[7]) for t in taken]

    def _presence(self, image: np.ndarray, keypoints: np.ndarray, box, size: float) -> tuple[float, float]:
        """The landmark network's hand-presence score on the upright crop around a palm, and the
        share of the 21 landmarks it places that sit on skin colours."""
        import cv2

        h, w = image.shape[:2]
        (wx, wy), (mx, my) = keypoints[0], keypoints[2]  # wrist, middle-finger knuckle
        angle = math.degrees(math.atan2(mx - wx, -(my - wy)))  # rotation that puts the fingers up
        cx, cy = (box[0] + box[2]) / 2 * w, (box[1] + box[3]) / 2 * h
        scale = LANDMARK_SIZE / (size * CROP_SCALE)
        m = cv2.getRotationMatrix2D((cx, cy), angle, scale)
        m[0, 2] += LANDMARK_SIZE / 2 - cx
        m[1, 2] += LANDMARK_SIZE / 2 - cy
        crop = cv2.warpAffine(image, m, (LANDMARK_SIZE, LANDMARK_SIZE), borderValue=(0, 0, 0))
        self.landmark.set_tensor(self.landmark.get_input_details()[0]["index"], (crop.astype(np.float32) / 255.0)[None])
        self.landmark.invoke()
        outs = self.landmark.get_output_details()
        landmarks = self.landmark.get_tensor(outs[0]["index"]).reshape(21, 3)[:, :2]  # crop pixels
        presence = float(self.landmark.get_tensor(outs[1]["index"]).reshape(-1)[0])
        return presence, skin_at(crop, landmarks)


@lru_cache(maxsize=2)
def load_hand_finder(threads: int = 2) -> HandFinder:
    """The bundled hand finder; its networks run on `threads` cores (perception runs between the
    backbone's batches, so both of a 2-core machine are free then)."""
    return HandFinder(threads=threads)


@contextlib.contextmanager
def _quiet_stderr():
    """File descriptor 2 to /dev/null for a native library's start-up chatter (Python's own
    sys.stderr, and any error raised, are unaffected)."""
    import os
    import sys

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
