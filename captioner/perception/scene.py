"""A run's scene, clip by clip: the objects the ImageNet head finds, where they move, who acts, where.

    watcher = SceneWatcher(synsets=["n04557648", "n03063599", ...], hands=load_hand_finder(), fps=30)
    for clip in clips(frames):                            # each clip's frames, images kept
        scene = watcher.observe([f.image for f in clip.frames], new_from=...)
        scene.acted_on.synsets, scene.acted_on.displacement, scene.acted_on.reach, scene.human

This is the "where to look" half of real-video recognition, and it only measures:
- **objects** — regions the ImageNet head calls one of the wanted synsets (regions.py), followed through
  the run: between detections a box moves with the median optical flow inside it, and a moved box is
  kept only where the head still sees the same object (else the track waits where it was last seen);
- **displacement** — how far each object moved in this clip, in units of its own size;
- **the end effector** — the hand when a confident human hand is in view (hands.py), else the far end
  of the largest moving region from where that region is anchored (a robot arm moves as one piece from
  its base; its gripper is the part farthest from the base); `reach` is each object's distance from it,
  in units of the object's size;
- **who acts** — the run's probability that a human hand does (hands.py evidence, accumulated).
What the measurements mean — grasp, move, release, the word for the object — is decided against the
ontology outside the captioner (rsk.kb.ontology.grounding). Everything is causal: a clip's scene
depends on it and the clips before it only.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from rsk.captioner.perception.regions import Region, RegionScorer, regions

FLOW_WIDTH = 320      # optical flow on frames scaled to this width
FLOW_SECONDS = 0.1    # between frames this far apart (every 3rd frame at 30 fps)
MIN_FLOW_SIDE = 32    # and never on a side under this
MOVING_SPEED = 0.02   # a pixel moves when it travels faster than 2 % of the frame width a second
MATCH_SIZES = 1.5     # a region continues a track when its centre is within this many box sizes
LOST_AFTER = 6        # clips without a detection before a track is no longer reported
KEPT_MASS = 0.5       # a moved box is kept where the head still gives half the track's mass there
CARRIED = 0.3         # an object that moved a third of its size within a clip was carried


@dataclass
class Track:
    """One object followed through a run (boxes in fractions of the frame)."""

    id: int
    box: np.ndarray            # (4,) x0, y0, x1, y1: where it is now
    probs: np.ndarray          # running mean of its regions' ImageNet softmax (1000,)
    mass: float                # its latest region's probability mass on the wanted classes
    seen: int                  # clips it was detected in
    last_seen: int             # the last clip it was detected in
    moved_before: bool = False  # it was carried in an earlier clip
    focus: float = 0.0         # manipulation seen at it so far (motion around it, its own moves)

    @property
    def size(self) -> float:
        return float(max(1e-3, ((self.box[2] - self.box[0]) + (self.box[3] - self.box[1])) / 2))

    @property
    def centre(self) -> np.ndarray:
        return (self.box[:2] + self.box[2:]) / 2


@dataclass(frozen=True)
class SceneObject:
    """What one clip measured about one tracked object."""

    track: int
    box: tuple[float, float, float, float]
    synsets: dict[str, float]  # WordNet 3.0 id -> ImageNet-head probability (the track's running mean)
    mass: float                # their sum: the probability that the region is one of the wanted objects
    displacement: float        # how far it moved in this clip, in units of its own size
    surroundings: float        # largest share of moving pixels around it (its box grown by one size)
    reach: float               # distance from the end effector, in units of its size (inf: none seen)
    detected: bool             # found by the ImageNet head in this clip's last frame
    moved_before: bool         # carried in an earlier clip of the run
    focus: float               # how strongly it has been the acted-on object


@dataclass(frozen=True)
class Scene:
    """One clip's measurements: objects (acted-on first), motion, the end effector and hands."""

    objects: tuple[SceneObject, ...]
    motion: float               # largest share of moving pixels in the frame over the clip
    effector: tuple[float, float] | None  # where the end effector is (fractions of the frame)
    effector_motion: float      # share of moving pixels around the end effector
    hand: float                 # the best confident hand's presence score in the clip (0: none)
    human: float                # the run's probability of a human manipulator after this clip
    frames: int                 # frames analysed

    @property
    def acted_on(self) -> SceneObject | None:
        return self.objects[0] if self.objects else None


@dataclass
class RunEvidence:
    """Hand evidence of a run, accumulated as a log-odds of 'a human acts' (causal).

    Per analysed frame, a confident hand is seen in a share DETECT_HUMAN of the frames a person works
    in (hands turn away, hold tools, leave the view) and in DETECT_ROBOT of a robot's (a dexterous
    robot hand, a person passing by). The log-odds is bounded, so that a long run does not become
    certain and one frame never decides a run that has shown the other kind for long.
    """

    log_odds: float = -1.0  # before any frame: a robot is likelier (robots are what rsk watches most)
    DETECT_HUMAN: float = 0.3
    DETECT_ROBOT: float = 0.02
    BOUND: float = 5.0

    def update(self, detected: bool) -> float:
        if detected:
            self.log_odds += float(np.log(self.DETECT_HUMAN / self.DETECT_ROBOT))
        else:
            self.log_odds += float(np.log((1 - self.DETECT_HUMAN) / (1 - self.DETECT_ROBOT)))
        self.log_odds = float(np.clip(self.log_odds, -self.BOUND, self.BOUND))
        return self.probability

    @property
    def probability(self) -> float:
        return float(1.0 / (1.0 + np.exp(-self.log_odds)))


class SceneWatcher:
    """Measures each clip of one run; one watcher per run (it keeps the run's tracks)."""

    def __init__(self, synsets: Sequence[str] | None = None, scorer: RegionScorer | None = None, hands=None,
                 fps: float = 30.0, min_mass: float = 0.35, make_hands: Callable[[], Any] | None = None):
        """`synsets`: the WordNet 3.0 ids (ImageNet classes) of the objects to look for (all 1000 when
        None); `hands`: a HandFinder, or `make_hands` a function making one when first needed; neither
        leaves the manipulator's kind to the prior. The networks load at the first clip observed."""
        from rsk.captioner.imagenet import imagenet_classes, imagenet_index

        self._scorer = scorer
        index = imagenet_index()
        wanted = [w for w in (synsets or index) if w in index]
        self.keep = np.array(sorted(index[w] for w in wanted), dtype=np.int64)
        self.wnids = [imagenet_classes()[i].wnid for i in self.keep]
        self._hands = hands
        self._make_hands = make_hands
        self.step = max(1, int(round(fps * FLOW_SECONDS)))
        self.step_seconds = self.step / fps
        self.min_mass = min_mass
        self.tracks: list[Track] = []
        self.clip = -1
        self.evidence = RunEvidence()
        self.effector: np.ndarray | None = None
        self._dis = None  # the optical flow engine, made at the first clip

    @property
    def scorer(self) -> RegionScorer:
        if self._scorer is None:
            from rsk.captioner.perception.regions import load_region_scorer

            self._scorer = load_region_scorer()
        return self._scorer

    @property
    def hands(self):
        if self._hands is None and self._make_hands is not None:
            self._hands, self._make_hands = self._make_hands(), None
        return self._hands

    def observe(self, images: Sequence[np.ndarray], new_from: int = 0) -> Scene:
        """Measure one clip: `images` its frames (RGB, in order), `new_from` the first frame no earlier
        clip covered; the flow runs from the frame before it to the clip's last frame."""
        self.clip += 1
        start = max(0, new_from - 1)
        picked = list(range(start, len(images), self.step))
        if picked[-1] != len(images) - 1:
            picked.append(len(images) - 1)
        last = images[-1]
        anchors = {t.id: t.box.copy() for t in self.tracks}
        motion, mask, shifts = self._flow([images[i] for i in picked])
        logits = self.scorer.logits(last)
        self._verify(logits, anchors)
        self._associate(merge_regions(regions(logits, keep=self.keep, min_mass=self.min_mass), self.keep))
        hand_box, hand = None, 0.0
        if self.hands is not None:
            confident = [h for h in self.hands(last) if h.confident]
            if confident:
                hand_box, hand = confident[0].box, confident[0].presence
            self.evidence.update(bool(confident))
        effector, effector_motion = self._effector(mask, hand_box)
        displacement = {}
        for t in self.tracks:
            moved = float(np.linalg.norm(t.centre - (anchors[t.id][:2] + anchors[t.id][2:]) / 2)) / t.size \
                if t.id in anchors else 0.0
            displacement[t.id] = moved
            if moved >= CARRIED:
                t.moved_before = True
        reach = self._focus(effector)
        self._interact(displacement, reach)
        objects = []
        for t in sorted(self.tracks, key=lambda t: -t.focus):
            if self.clip - t.last_seen > LOST_AFTER:
                continue
            kept = t.probs[self.keep]
            objects.append(SceneObject(
                t.id, tuple(float(v) for v in t.box), {w: float(p) for w, p in zip(self.wnids, kept) if p >= 1e-4},
                float(kept.sum()), displacement.get(t.id, 0.0), self._around.get(t.id, 0.0),
                reach.get(t.id, float("inf")),
                t.last_seen == self.clip, t.moved_before, t.focus))
        return Scene(tuple(objects), motion, None if effector is None else (float(effector[0]), float(effector[1])),
                     effector_motion, hand, self.evidence.probability, len(picked))

    # --- motion -------------------------------------------------------------------------------------

    def _flow(self, images: list[np.ndarray]):
        """Dense optical flow between consecutive images: each track's box moves with the median flow
        inside it. Returns the largest moving share of the frame, the union of moving pixels (mask at
        flow resolution) and each track's summed shift."""
        import cv2

        if self._dis is None:  # dense inverse search (Kroeger et al. 2016), its "fast" preset
            self._dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_FAST)
        grays = []
        for im in images:
            h, w = im.shape[:2]
            gw = max(MIN_FLOW_SIDE, min(FLOW_WIDTH, w))  # a tiny frame is scaled up: DIS needs 12 px or more
            gh = max(MIN_FLOW_SIDE, int(round(h * gw / w)))
            grays.append(cv2.resize(cv2.cvtColor(im, cv2.COLOR_RGB2GRAY), (gw, gh), interpolation=cv2.INTER_AREA))
        gh, gw = grays[0].shape
        mask = np.zeros((gh, gw), bool)
        shifts = {t.id: np.zeros(2) for t in self.tracks}
        self._around = {t.id: 0.0 for t in self.tracks}
        share = 0.0
        for a, b in zip(grays, grays[1:]):
            flow = self._dis.calc(a, b, None)  # (h, w, 2) pixels
            square = flow * flow  # moving: faster than MOVING_SPEED (squared, without a square root per pixel)
            moving = square[..., 0] + square[..., 1] > (MOVING_SPEED * gw * self.step_seconds) ** 2
            share = max(share, float(moving.mean()))
            mask |= moving
            for t in self.tracks:
                x0, y0, x1, y1 = _pixels(t.box, gw, gh)
                if x1 <= x0 or y1 <= y0:
                    continue
                med = np.median(flow[y0:y1, x0:x1].reshape(-1, 2), axis=0) / [gw, gh]
                shifts[t.id] += med
                t.box = t.box + np.array([med[0], med[1], med[0], med[1]])
                X0, Y0, X1, Y1 = _pixels(t.box + t.size * np.array([-1, -1, 1, 1]), gw, gh)
                if X1 > X0 and Y1 > Y0:
                    self._around[t.id] = max(self._around[t.id], float(moving[Y0:Y1, X0:X1].mean()))
        return share, mask, shifts

    def _effector(self, mask: np.ndarray, hand_box) -> tuple[np.ndarray | None, float]:
        """Where the end effector is: a confident hand's centre, else the far end of the largest
        moving region from its anchor (the region's pixel nearest the frame border), else where it was."""
        import cv2

        gh, gw = mask.shape
        point = None
        if hand_box is not None:
            point = np.array([(hand_box[0] + hand_box[2]) / 2, (hand_box[1] + hand_box[3]) / 2])
        elif mask.mean() > 0.002:
            clean = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
            n, labels, stats, _ = cv2.connectedComponentsWithStats(clean, connectivity=8)
            if n > 1:
                biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
                ys, xs = np.nonzero(labels == biggest)
                border = np.minimum.reduce([xs, ys, gw - 1 - xs, gh - 1 - ys])
                root = int(np.argmin(border))
                far = int(np.argmax((xs - xs[root]) ** 2 + (ys - ys[root]) ** 2))
                point = np.array([(xs[far] + 0.5) / gw, (ys[far] + 0.5) / gh])
        if point is not None:
            self.effector = point
        if self.effector is None:
            return None, 0.0
        x, y = int(self.effector[0] * gw), int(self.effector[1] * gh)
        r = max(2, gw // 20)
        around = mask[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]
        return self.effector, float(around.mean()) if around.size else 0.0

    # --- objects ------------------------------------------------------------------------------------

    def _verify(self, logits: np.ndarray, anchors: dict[int, np.ndarray]) -> None:
        """A box the flow moved is kept only where the head still sees its object; else it goes back to
        where it was at the clip's start (the flow followed something else: an arm passing over it)."""
        gh, gw, _ = logits.shape
        for t in self.tracks:
            if t.id not in anchors or np.allclose(t.box, anchors[t.id]):
                continue
            x0, y0, x1, y1 = _pixels(t.box, gw, gh)
            if x1 <= x0 or y1 <= y0:
                t.box = anchors[t.id]
                continue
            mean = logits[y0:y1, x0:x1].reshape(-1, logits.shape[2]).mean(0)
            p = np.exp(mean - mean.max())
            p /= p.sum()
            here = float(p[self.keep].sum())
            similar = float(np.dot(_unit(p, self.keep), _unit(t.probs, self.keep)))
            if here < KEPT_MASS * t.mass or similar < 0.5:
                t.box = anchors[t.id]

    def _associate(self, found: list[Region]) -> None:
        """Found regions continue the nearest compatible track, or start one."""
        free = list(found)
        for t in sorted(self.tracks, key=lambda t: -t.focus):
            if not free:
                break
            best, best_d = None, MATCH_SIZES
            for r in free:
                d = float(np.linalg.norm(np.array(r.centre) - t.centre)) / t.size
                similar = float(np.dot(_unit(r.probs, self.keep), _unit(t.probs, self.keep)))
                if similar >= 0.5 and d < best_d:
                    best, best_d = r, d
            if best is not None:
                free.remove(best)
                t.box = np.array(best.box, np.float64)
                t.probs = (t.probs * t.seen + best.probs) / (t.seen + 1)
                t.mass, t.seen, t.last_seen = best.mass, t.seen + 1, self.clip
        for r in free:
            self.tracks.append(Track(len(self.tracks), np.array(r.box, np.float64), r.probs.astype(np.float64),
                                     r.mass, 1, self.clip))

    def _focus(self, effector: np.ndarray | None) -> dict[int, float]:
        """Each object's distance from the end effector, in its sizes."""
        reach: dict[int, float] = {}
        if effector is None:
            return reach
        for t in self.tracks:
            x0, y0, x1, y1 = t.box
            dx = max(x0 - effector[0], 0.0, effector[0] - x1)
            dy = max(y0 - effector[1], 0.0, effector[1] - y1)
            reach[t.id] = float(np.hypot(dx, dy)) / t.size
        return reach

    def _interact(self, displacement: dict[int, float], reach: dict[int, float]) -> None:
        """Focus accumulates manipulation at an object: motion around it, its own displacement, the
        end effector's nearness; the object manipulated most so far is the acted-on one."""
        for t in self.tracks:
            near = 1.0 / (1.0 + reach.get(t.id, float("inf")))  # 1 at the effector, 0.5 one size away
            t.focus += self._around.get(t.id, 0.0) + min(displacement.get(t.id, 0.0), 2.0) + 0.5 * near


def _pixels(box, w: int, h: int):
    x0, y0, x1, y1 = box
    return (max(0, int(np.floor(x0 * w))), max(0, int(np.floor(y0 * h))),
            min(w, int(np.ceil(x1 * w))), min(h, int(np.ceil(y1 * h))))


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
