"""A run's scene, clip by clip: the objects the ImageNet head finds, where they move, who acts.

    watcher = SceneWatcher(keep=object_indices)          # ImageNet indices of the ontology's objects
    for clip in clips(frames):                            # each clip's frames, images kept
        scene = watcher.observe([f.image for f in clip.frames], [f.t for f in clip.frames])
        scene.objects, scene.human, scene.acted_on

This is the "where to look" half of real-video recognition, and it only measures: which regions hold
an object (regions.py), how far each object moved in this clip in units of its own size (dense
optical flow inside its box), how much of its surroundings moved (a manipulator at work there), and
whether a human hand is in view (hands.py). What those measurements mean — grasp, move, release, the
word for the object — is decided against the ontology, outside the captioner.

Objects are tracked across the clips of a run: an object found again near where its box moved to is
the same track, so `moved_before` (it was carried earlier in the run) and `interaction` (how much
manipulation happened at it so far) accumulate; the acted-on object is the track with the most
interaction. Everything is causal: a clip's scene depends only on it and the clips before it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from rsk.captioner.perception.regions import Region, RegionScorer, regions

FLOW_WIDTH = 480      # optical flow on frames scaled to this width
FLOW_STEP = 3         # between every 3rd frame of a clip's new frames
MOVING_PX = 1.0       # a pixel moves when its flow exceeds this (in FLOW_WIDTH pixels per step)
NEIGHBOURHOOD = 1.0   # an object's surroundings: its box grown by this many box sizes on each side
MATCH_SIZES = 1.5     # a region continues a track when its centre is within this many box sizes
LOST_AFTER = 4        # clips without a detection before a track is no longer looked for


@dataclass
class Track:
    """One object followed through a run (boxes in fractions of the frame)."""

    id: int
    box: np.ndarray            # (4,) x0, y0, x1, y1: where it is now
    home: np.ndarray           # where it was first seen
    probs: np.ndarray          # running mean of its regions' ImageNet softmax (1000,)
    mass: float                # its latest region's probability mass on the wanted classes
    seen: int                  # clips it was detected in
    last_seen: int             # the last clip it was detected in
    moved_before: bool = False  # it was carried in an earlier clip
    interaction: float = 0.0   # accumulated surrounding motion and own displacement

    @property
    def size(self) -> float:
        return float(max(1e-3, ((self.box[2] - self.box[0]) + (self.box[3] - self.box[1])) / 2))


@dataclass(frozen=True)
class SceneObject:
    """What one clip measured about one tracked object."""

    track: int
    box: tuple[float, float, float, float]
    probs: np.ndarray          # ImageNet softmax (1000,), the track's running mean
    mass: float
    displacement: float        # how far it moved in this clip, in units of its own size
    surroundings: float        # share of moving pixels around it (its box grown by NEIGHBOURHOOD)
    detected: bool             # found by the ImageNet head in this clip (else carried by the flow)
    moved_before: bool         # carried in an earlier clip of the run
    interaction: float


@dataclass(frozen=True)
class Scene:
    """One clip's measurements: objects (acted-on first), motion, and hands."""

    objects: tuple[SceneObject, ...]
    motion: float               # share of moving pixels in the whole frame
    hand: float                 # the best confident hand's presence score in the clip (0: none)
    human: float                # the run's probability of a human manipulator after this clip
    frames: int                 # frames analysed

    @property
    def acted_on(self) -> SceneObject | None:
        return self.objects[0] if self.objects else None


@dataclass
class _RunEvidence:
    """Hand evidence of a run, accumulated as a log-odds of 'a human acts' (causal)."""

    log_odds: float = 0.0
    # per analysed frame: a confident hand is seen in a share DETECT_HUMAN of the frames a human
    # works in (hands turn away, hold tools, leave the view) and in DETECT_ROBOT of a robot's (a
    # dexterous robot hand, a person passing by); bounded so that one frame never decides a run
    DETECT_HUMAN: float = 0.3
    DETECT_ROBOT: float = 0.02
    BOUND: float = 6.0

    def update(self, detected: bool) -> float:
        if detected:
            self.log_odds += np.log(self.DETECT_HUMAN / self.DETECT_ROBOT)
        else:
            self.log_odds += np.log((1 - self.DETECT_HUMAN) / (1 - self.DETECT_ROBOT))
        self.log_odds = float(np.clip(self.log_odds, -self.BOUND, self.BOUND))
        return 1.0 / (1.0 + np.exp(-self.log_odds))


class SceneWatcher:
    """Measures each clip of one run; one watcher per run (it keeps the run's tracks)."""

    def __init__(self, scorer: RegionScorer | None = None, keep: np.ndarray | None = None, hands=None,
                 min_mass: float = 0.35):
        from rsk.captioner.perception.regions import load_region_scorer

        self.scorer = scorer or load_region_scorer()
        self.keep = keep
        self.hands = hands
        self.min_mass = min_mass
        self.tracks: list[Track] = []
        self.clip = -1
        self.evidence = _RunEvidence()
        self._prev_gray: np.ndarray | None = None
        self._prev_index: int | None = None

    def observe(self, images: Sequence[np.ndarray], new_from: int = 0) -> Scene:
        """Measure one clip: `images` its frames (RGB, in order), `new_from` the first frame no earlier
        clip covered; the flow runs from the frame before it to the clip's last frame."""
        self.clip += 1
        start = max(0, new_from - 1)
        picked = list(range(start, len(images), FLOW_STEP))
        if picked[-1] != len(images) - 1:
            picked.append(len(images) - 1)
        motion = self._flow([images[i] for i in picked])
        self._associate(self._detect(images[-1]))
        hand = 0.0
        human = 0.5
        if self.hands is not None:
            confident = [h.presence for h in self.hands(images[-1]) if h.confident]
            hand = max(confident, default=0.0)
            human = self.evidence.update(bool(confident))
        objects = []
        for t in self.tracks:
            if self.clip - t.last_seen > LOST_AFTER:
                continue
            d, s = self._moves.get(t.id, (0.0, 0.0))
            objects.append(SceneObject(t.id, tuple(float(v) for v in t.box), t.probs.astype(np.float32), t.mass,
                                       d, s, t.last_seen == self.clip, t.moved_before, t.interaction))
        objects.sort(key=lambda o: -o.interaction)
        return Scene(tuple(objects), motion, hand, human, len(picked))

    # --- motion -------------------------------------------------------------------------------------

    def _flow(self, images: list[np.ndarray]) -> float:
        """Dense optical flow between consecutive images moves each track's box with the median flow
        inside it; records per track its displacement (in its own sizes) and the largest share of
        moving pixels around it; returns the largest moving share of the whole frame."""
        import cv2

        self._moves: dict[int, tuple[float, float]] = {}
        grays = []
        for im in images:
            h, w = im.shape[:2]
            gw = min(FLOW_WIDTH, w)
            gh = max(8, int(round(h * gw / w)))
            grays.append(cv2.resize(cv2.cvtColor(im, cv2.COLOR_RGB2GRAY), (gw, gh), interpolation=cv2.INTER_AREA))
        shift = {t.id: np.zeros(2) for t in self.tracks}
        around = {t.id: 0.0 for t in self.tracks}
        moving_share = 0.0
        for a, b in zip(grays, grays[1:]):
            flow = cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 15, 3, 5, 1.2, 0)  # (h, w, 2) pixels
            gh, gw = a.shape
            moving = np.linalg.norm(flow, axis=2) > MOVING_PX
            moving_share = max(moving_share, float(moving.mean()))
            for t in self.tracks:
                x0, y0, x1, y1 = self._pixels(t.box, gw, gh)
                if x1 <= x0 or y1 <= y0:
                    continue
                med = np.median(flow[y0:y1, x0:x1].reshape(-1, 2), axis=0) / [gw, gh]
                shift[t.id] += med
                t.box = t.box + np.array([med[0], med[1], med[0], med[1]])
                grown = t.box + NEIGHBOURHOOD * t.size * np.array([-1, -1, 1, 1])
                X0, Y0, X1, Y1 = self._pixels(grown, gw, gh)
                if X1 > X0 and Y1 > Y0:
                    around[t.id] = max(around[t.id], float(moving[Y0:Y1, X0:X1].mean()))
        for t in self.tracks:
            self._moves[t.id] = (float(np.linalg.norm(shift[t.id])) / t.size, around[t.id])
        return moving_share

    @staticmethod
    def _pixels(box, w: int, h: int):
        x0, y0, x1, y1 = box
        return (max(0, int(np.floor(x0 * w))), max(0, int(np.floor(y0 * h))),
                min(w, int(np.ceil(x1 * w))), min(h, int(np.ceil(y1 * h))))

    # --- objects ------------------------------------------------------------------------------------

    def _detect(self, image: np.ndarray) -> list[Region]:
        return merge_regions(regions(self.scorer.logits(image), keep=self.keep, min_mass=self.min_mass), self.keep)

    def _associate(self, found: list[Region]) -> None:
        """Found regions continue the nearest compatible track (moved by the flow), or start one."""
        free = list(found)
        for t in sorted(self.tracks, key=lambda t: -t.interaction):
            if self.clip - t.last_seen > LOST_AFTER or not free:
                continue
            best, best_d = None, MATCH_SIZES
            for r in free:
                c = np.array(r.centre)
                d = np.linalg.norm(c - (t.box[:2] + t.box[2:]) / 2) / t.size
                similar = float(np.dot(_unit(r.probs, self.keep), _unit(t.probs, self.keep)))
                if similar >= 0.5 and d < best_d:
                    best, best_d = r, d
            if best is not None:
                free.remove(best)
                t.box = np.array(best.box, np.float64)
                t.probs = (t.probs * t.seen + best.probs) / (t.seen + 1)
                t.mass, t.seen, t.last_seen = best.mass, t.seen + 1, self.clip
        for r in free:
            self.tracks.append(Track(len(self.tracks), np.array(r.box, np.float64), np.array(r.box, np.float64),
                                     r.probs.astype(np.float64), r.mass, 1, self.clip))
        for t in self.tracks:
            d, s = self._moves.get(t.id, (0.0, 0.0))
            t.interaction += s + min(d, 2.0)
            if d >= 0.5:
                t.moved_before = True


def _unit(p: np.ndarray, keep: np.ndarray | None) -> np.ndarray:
    v = p[keep] if keep is not None else p
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def merge_regions(found: list[Region], keep: np.ndarray | None = None) -> list[Region]:
    """Regions that touch and agree on their most probable class (among `keep`) become one (box union,
    mass-weighted probabilities): a small object at a high resolution is reported cell by cell."""
    def top(r: Region) -> int:
        return int(keep[np.argmax(r.probs[keep])]) if keep is not None else int(np.argmax(r.probs))

    merged: list[Region] = []
    for r in sorted(found, key=lambda r: -r.mass):
        for i, m in enumerate(merged):
            if top(m) == top(r) and _touch(r.box, m.box):
                w = m.mass / (m.mass + r.mass)
                box = (min(m.box[0], r.box[0]), min(m.box[1], r.box[1]), max(m.box[2], r.box[2]), max(m.box[3], r.box[3]))
                merged[i] = Region(box, max(m.cells, r.cells), (w * m.probs + (1 - w) * r.probs).astype(np.float32),
                                   max(m.mass, r.mass))
                break
        else:
            merged.append(r)
    return merged


def _touch(a, b, slack: float = 1e-6) -> bool:
    return a[0] <= b[2] + slack and b[0] <= a[2] + slack and a[1] <= b[3] + slack and b[1] <= a[3] + slack
