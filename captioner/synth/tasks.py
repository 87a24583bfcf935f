"""Task scripts: what happens in a video, phase by phase, with its command annotation.

    plan = plan_video("train", index=3, seed=0, width=320, height=240)

A plan is pure data (objects, manipulators, phases); `render.py` plays it frame by frame. Every
random choice comes from one generator seeded by the video's own seed, so a plan, and the frames
drawn from it, depend on (split, seed, index) alone.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rsk.errors import UsageError

from .manipulators import Human, Wam
from .objects import CAN_HOLD, CONTAINERS, DESTINATIONS, TRANSPARENT, Pose, SceneObject, transform
from .scene import Scene, make_scene, object_look, place_objects

FPS = 30.0
SPLITS = ("train", "stream", "unknown", "complex")
# Seeds of different splits live in disjoint ranges: training and evaluation never share one.
SPLIT_OFFSET = {"train": 0, "stream": 1_000_000_000, "unknown": 2_000_000_000, "complex": 3_000_000_000}
MAX_SEED = 10_000
MAX_VIDEOS = 100_000
TRAIN_TASKS = ("human_grasp_pour", "wam_grasp_pour", "human_point_and_intend", "wam_point_and_intend")
EVAL_TASKS = {
    "stream": ("eval_human_grasp_pour_stream",),
    "unknown": ("eval_human_grasp_pour_unknown", "eval_wam_grasp_pour_unknown"),
    "complex": ("eval_wam_grasp_pour_complex",),
}
# Sources in the order the training split walks through them: each seed's videos 0-15, 16-31, ... use every
# container (iron_pan as the destination of oil in the first 16) and every substance at least once.
SCHEDULE = (
    ("glass_cup", "cold_water"), ("oil_bottle", "cold_oil"), ("paper_cup", "hot_water"),
    ("cereal_box", "cereal_flake"), ("milk_can", "cold_milk"), ("pasta_box", "pasta"),
    ("glass_mug", "hot_milk"), ("rice_bag", "rice"), ("plastic_bottle", "beverage"),
    ("centric_mug", "hot_water"), ("blender_cup", "cold_milk"), ("glass_water_kettle", "cold_water"),
    ("hard_water_kettle", "hot_water"), ("hard_bottle", "cold_water"), ("iron_pot", "hot_water"),
    ("centric_bowl", "cold_milk"),
)
FIRST_DESTINATION = {"oil_bottle": "iron_pan"}
MAX_TILT = {"cup": 1.75, "blender": 1.6, "mug": 1.75, "bowl": 1.5, "bottle": 2.1, "kettle": 1.0, "pot": 1.4,
            "pan": 1.3, "box": 2.0, "bag": 2.0, "can": 1.9}


def schedule_shift(seed: int, cycle: int) -> int:
    """How far the training split's source schedule is rotated in this seed's `cycle`-th 16 videos.

    The task is video index mod 4 and the source walks SCHEDULE, 16 long: unrotated, each source would
    only ever be seen with one task, so with one manipulator, and a model learns "a human pours from a
    glass_cup or a milk_can" instead of looking at the object (the evaluation splits draw the source
    at random, whoever pours). Rotating by (cycle + seed + 1) mod 4 places pairs every source with
    every task over the cycles and seeds of a dataset; video 0 of seed 7 (examples/pour) is unrotated.
    """
    return (cycle + seed + 1) % len(TRAIN_TASKS)


def video_seed(split: str, seed: int, index: int) -> int:
    """The one integer that determines a video; disjoint ranges per split."""
    if split not in SPLIT_OFFSET:
        raise UsageError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)} or all")
    if not 0 <= seed < MAX_SEED:
        raise UsageError(f"--seed {seed} out of range; use 0 <= seed < {MAX_SEED}")
    if not 0 <= index < MAX_VIDEOS:
        raise UsageError(f"video index {index} out of range; at most {MAX_VIDEOS} videos per split")
    return SPLIT_OFFSET[split] + seed * MAX_VIDEOS + index


@dataclass
class Phase:
    """A stretch of frames in which one manipulator moves its effector to `to` (minimum jerk)."""

    actor: str  # key into VideoPlan.actors
    command: str | None  # the sentence annotating these frames (None: unannotated)
    action: str | None
    target: str | None  # object label ("glass_cup#0"), substance token, or actor token
    n: int
    to: tuple[float, float]
    mode0: str = "open"
    mode1: str = "open"
    switch: float = 0.7  # fraction of the phase at which the hand mode changes
    grab: int | None = None  # object ident attached at the switch
    drop: bool = False  # the held object is put down at the switch
    tilt: float = 0.0  # peak tilt of the held object (pour)
    pour: tuple[int, int, float] | None = None  # (source ident, destination ident, fill poured)
    kb: tuple[str, ...] = ()


@dataclass
class VideoPlan:
    name: str
    task: str
    split: str
    index: int
    seed: int
    scene: Scene
    objects: list[SceneObject]
    actors: dict[str, Human | Wam]
    start: dict[str, tuple[float, float]]
    phases: list[Phase]
    mirror: dict[int, bool] = field(default_factory=dict)  # per object: pours towards -x
    fps: float = FPS

    @property
    def n_frames(self) -> int:
        return sum(p.n for p in self.phases)

    def segments(self) -> list[tuple[int, int, Phase]]:
        """(start, end inclusive, first phase) of each annotated segment; equal neighbours merge."""
        out: list[tuple[int, int, Phase]] = []
        t = 0
        for ph in self.phases:
            if ph.command is not None:
                if out and out[-1][2].command == ph.command and out[-1][1] == t - 1:
                    out[-1] = (out[-1][0], t + ph.n - 1, out[-1][2])
                else:
                    out.append((t, t + ph.n - 1, ph))
            t += ph.n
        return out


def _n(rng: np.random.Generator, lo: int, hi: int, slow: float = 1.0) -> int:
    return max(4, int(round(rng.integers(lo, hi + 1) * slow)))


def _choose_destination(rng, sub: str, src: str, forced: str | None = None) -> str:
    if forced:
        return forced
    opts = [d for d in DESTINATIONS[sub] if d != src]
    return opts[int(rng.integers(len(opts)))]


def _distractors(rng, k: int, src: str, sub: str, exclude: set[str]) -> list[tuple[str, str | None, float]]:
    """Other objects: often holding the same substance (colour alone cannot find the source)."""
    pool = [t for t in CONTAINERS if t not in exclude]
    out = []
    for _ in range(k):
        if rng.random() < 0.15:
            tok = src  # the same class as the source, beside it
        else:
            tok = pool[int(rng.integers(len(pool)))]
        holds = CAN_HOLD[tok]
        if sub in holds and rng.random() < 0.5:
            s = sub
        elif rng.random() < 0.3:
            s = None
        else:
            s = holds[int(rng.integers(len(holds)))]
        out.append((tok, s, float(rng.uniform(0.4, 0.9)) if s else 0.0))
    return out


def _with(sub: str | None, fill: float) -> str:
    """The `with` clause, said only while the container visibly holds something."""
    return f" with {sub}" if sub and fill > 0.08 else ""


def _hand_entry(rng, scene: Scene, near_x: float) -> tuple[float, float]:
    w, h = scene.width, scene.height
    return float(np.clip(near_x + rng.uniform(-0.15, 0.15) * w, 0.1 * w, 0.9 * w)), h * 1.25


def plan_video(split: str, index: int, seed: int = 0, width: int = 320, height: int = 240) -> VideoPlan:
    """Plan one video of a split: its scene, objects, manipulators and annotated phases."""
    vseed = video_seed(split, seed, index)
    rng = np.random.default_rng(vseed)
    if split == "train":
        task = TRAIN_TASKS[index % len(TRAIN_TASKS)]
    else:
        tasks = EVAL_TASKS[split]
        task = tasks[index % len(tasks)]
    base = task.removeprefix("eval_")
    robot = base.startswith("wam")
    pointing = "point" in base or split == "complex"
    domain = "unknown" if split == "unknown" else "train"
    scene = make_scene(rng, width, height, "third" if robot else "ego", domain)

    # what is poured, from what, into what
    if split == "train":
        cycle = index // len(SCHEDULE)
        src, sub = SCHEDULE[(index + schedule_shift(seed, cycle)) % len(SCHEDULE)]
        if cycle:
            holds = [s for s in CAN_HOLD[src] if any(d != src for d in DESTINATIONS[s])]
            sub = holds[cycle % len(holds)]
        dst = _choose_destination(rng, sub, src, FIRST_DESTINATION.get(src) if cycle == 0 else None)
    else:
        src = list(CONTAINERS)[int(rng.integers(len(CONTAINERS)))]
        while src == "iron_pan":
            src = list(CONTAINERS)[int(rng.integers(len(CONTAINERS)))]
        holds = [s for s in CAN_HOLD[src] if any(d != src for d in DESTINATIONS[s])]
        sub = holds[int(rng.integers(len(holds)))]
        dst = _choose_destination(rng, sub, src)
    if split == "complex":
        k = int(rng.integers(2, 4))
    else:
        k = int(rng.choice([0, 1, 2, 3], p=[0.2, 0.4, 0.3, 0.1]))
    others = _distractors(rng, k, src, sub, {dst})
    if split == "complex":
        # several plausible sources holding the same substance: only the pointing tells which one
        same = [t for t in CONTAINERS if sub in CAN_HOLD[t] and t not in (dst,)]
        others[0] = (same[int(rng.integers(len(same)))], sub, float(rng.uniform(0.5, 0.9)))
    fill0 = float(rng.uniform(0.55, 0.9))
    dfill = 0.0 if rng.random() < 0.7 else float(rng.uniform(0.05, 0.15))
    tokens = [src, dst] + [o[0] for o in others]
    fills = [(sub, fill0), (sub if dfill else None, dfill)] + [(o[1], o[2]) for o in others]
    looks = [object_look(rng, t, domain) for t in tokens]
    objs = place_objects(rng, scene, tokens, fills, looks)
    s_obj, d_obj = objs[0], objs[1]
    sgn = 1 if d_obj.x >= s_obj.x else -1
    mirror = {s_obj.ident: sgn < 0}
    w, h, u = width, height, scene.unit

    actors: dict[str, Human | Wam] = {}
    start: dict[str, tuple[float, float]] = {}
    agent = "wam" if robot else "human"
    skin = tuple(int(c) for c in np.array([rng.uniform(90, 170), rng.uniform(120, 190), rng.uniform(170, 235)]))
    sleeve = tuple(int(c) for c in rng.uniform(30, 220, 3))
    if robot:
        bx = 0.05 * w if sgn > 0 else 0.95 * w
        by = scene.horizon + (h - scene.horizon) * rng.uniform(0.75, 0.95)
        arm = Wam((bx, by), link=0.47 * w, unit=u, side=sgn)
        actors["wam"] = arm
        start["wam"] = (bx + sgn * 0.22 * w, by - 0.3 * h)
    if not robot or pointing:
        gx = s_obj.x - sgn * 0.12 * w if not robot else (0.7 * w if sgn > 0 else 0.3 * w)
        entry = _hand_entry(rng, scene, gx)
        actors["human"] = Human(entry, skin, sleeve, u)
        start["human"] = (entry[0], h * 1.12)

    stream = split == "stream"
    slow = {"human": 1.0, "wam": 1.35}
    phases: list[Phase] = []
    ps = s_obj.label

    def add(actor, command, action, target, n, to, **kw):
        phases.append(Phase(actor, command, action, target, n, (float(to[0]), float(to[1])), **kw))

    # a few unannotated frames before anything happens
    first = "human" if "human" in actors else "wam"
    add(first, None, None, None, _n(rng, 4, 14), start[first])

    src_pose = Pose(s_obj.x, s_obj.y, 0.0, mirror[s_obj.ident])
    grasp_pt = transform(s_obj, src_pose, np.array([s_obj.geom.grasp]))[0]
    centre = np.array([s_obj.x, s_obj.y - s_obj.height / 2])

    if pointing:
        hum = actors["human"]
        d = centre - np.array(hum.entry)
        d /= np.linalg.norm(d)
        tip = 10.5 * u + 0.05 * h + s_obj.geom.width * s_obj.height / 2 * abs(d[0])
        p_point = centre - d * tip
        add("human", "human empty_move", "empty_move", "human", _n(rng, 25, 40), p_point + d * -4 * u,
            mode0="open", mode1="point", switch=0.8, kb=("human moves empty",))
        add("human", f"human point {s_obj.token}", "point", ps, _n(rng, 30, 45), p_point, mode0="point",
            mode1="point", kb=(f"human pointsAt {s_obj.token}",))
        if robot:
            add("human", "human empty_move", "empty_move", "human", _n(rng, 20, 32), start["human"],
                mode0="point", mode1="open", switch=0.3, kb=("human moves empty",))

    m = agent
    sl = slow[m]
    pre = grasp_pt + np.array([-sgn * 0.07 * w, 0.05 * h])
    if stream and rng.random() < 0.8:
        # a task-irrelevant detour before reaching
        wander = np.array([rng.uniform(0.2, 0.8) * w, rng.uniform(scene.horizon + 0.1 * h, 0.85 * h)])
        add(m, f"{m} empty_move", "empty_move", m, _n(rng, 30, 50, sl), wander, kb=(f"{m} moves empty",))
    add(m, f"{m} empty_move", "empty_move", m, _n(rng, 30, 55, sl * (rng.uniform(1.6, 2.4) if stream else 1)),
        pre, kb=(f"{m} moves empty",))
    add(m, f"{m} grasp {s_obj.token}", "grasp", ps, _n(rng, 15, 25, sl), grasp_pt, mode0="open",
        mode1="closed", switch=0.7, grab=s_obj.ident, kb=(f"{m} grasps {s_obj.token}",))
    lift = grasp_pt + np.array([0.0, -0.12 * h])
    with_s = _with(sub, fill0)
    hold_kb = (f"{m} holds {s_obj.token}",) + ((f"{s_obj.token} contains {sub}",) if with_s else ())
    move_kb = (f"{m} moves {s_obj.token}",) + ((f"{s_obj.token} contains {sub}",) if with_s else ())
    add(m, f"{m} hold {s_obj.token}{with_s}", "hold", ps, _n(rng, 20, 35, sl), lift, mode0="closed",
        mode1="closed", kb=hold_kb)

    # where the effector must be so that the tilted mouth sits over the destination
    tilt = MAX_TILT[s_obj.shape]
    tilted = Pose(0.0, 0.0, tilt, mirror[s_obj.ident])
    rel = (transform(s_obj, tilted, np.array([s_obj.geom.mouth]))[0]
           - transform(s_obj, tilted, np.array([s_obj.geom.grasp]))[0])
    rim = d_obj.geom.rim
    d_top = np.array([d_obj.x, d_obj.y + (rim[0] if rim else -1.0) * d_obj.height])
    mouth_goal = d_top + np.array([-sgn * d_obj.geom.width * d_obj.height * 0.12,
                                   -max(0.3 * s_obj.height, 0.07 * h)])
    p_pour = mouth_goal - rel
    p_pour[1] = max(p_pour[1], scene.horizon * 0.5)
    if stream and rng.random() < 0.7:
        mid = (lift + p_pour) / 2 + np.array([rng.uniform(-0.1, 0.1) * w, rng.uniform(-0.12, 0.0) * h])
        add(m, f"{m} move {s_obj.token}{with_s}", "move", ps, _n(rng, 25, 40, sl * 1.5), mid, mode0="closed",
            mode1="closed", kb=move_kb)
        add(m, f"{m} hold {s_obj.token}{with_s}", "hold", ps, _n(rng, 20, 45), mid, mode0="closed",
            mode1="closed", kb=hold_kb)
    add(m, f"{m} move {s_obj.token}{with_s}", "move", ps, _n(rng, 30, 50, sl), p_pour, mode0="closed",
        mode1="closed", kb=move_kb)
    partial = s_obj.material in TRANSPARENT and rng.random() < 0.35
    amount = fill0 * (rng.uniform(0.45, 0.7) if partial else 1.0)
    add(m, f"{m} pour {sub} from {s_obj.token} to {d_obj.token}", "pour", sub, _n(rng, 55, 85, sl), p_pour,
        mode0="closed", mode1="closed", tilt=tilt, pour=(s_obj.ident, d_obj.ident, amount),
        kb=(f"{m} pours {sub}", f"{sub} pouredFrom {s_obj.token}", f"{sub} pouredInto {d_obj.token}"))
    left = fill0 - amount
    with_r = _with(sub, left)
    back_kb = (f"{m} moves {s_obj.token}",) + ((f"{s_obj.token} contains {sub}",) if with_r else ())
    if stream and rng.random() < 0.6:
        wig = p_pour + np.array([rng.uniform(-0.15, 0.15) * w, rng.uniform(-0.1, 0.02) * h])
        add(m, f"{m} move {s_obj.token}{with_r}", "move", ps, _n(rng, 25, 40, sl), wig, mode0="closed",
            mode1="closed", kb=back_kb)
    add(m, f"{m} move {s_obj.token}{with_r}", "move", ps, _n(rng, 30, 45, sl), lift, mode0="closed",
        mode1="closed", kb=back_kb)
    add(m, f"{m} release {s_obj.token}", "release", ps, _n(rng, 18, 28, sl), grasp_pt, mode0="closed",
        mode1="open", switch=0.75, drop=True, kb=(f"{m} releases {s_obj.token}",))
    away = start[m] if m == "human" else np.array(start[m]) + np.array([0, rng.uniform(-0.05, 0.05) * h])
    add(m, f"{m} empty_move", "empty_move", m, _n(rng, 25, 40, sl), away, kb=(f"{m} moves empty",))
    add(m, None, None, None, _n(rng, 0, 10), away)

    name = f"{task}_{seed:04d}_{index:05d}"
    return VideoPlan(name, task, split, index, vseed, scene, objs, actors, start, phases, mirror)
