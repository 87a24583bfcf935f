"""Play a plan frame by frame: the static background once, the moving parts composited per frame.

    for image, truth in render_video(plan): ...   # image: HxWx3 uint8 BGR; truth: a JSON-able dict

The background (wall, table, lighting, the objects that never move) is drawn once per video into
a padded canvas; a frame is a crop of it at the camera shake offset, plus the objects that move
or fill, the pour stream and the manipulators.
"""
from __future__ import annotations

import dataclasses
from typing import Iterator

import cv2
import numpy as np

from .manipulators import HandPose, Human, Wam, draw_human, draw_wam
from .objects import ONE, SHIFT, SUBSTANCES, Pose, draw_object, mouth_point, top_centre, transform
from .scene import draw_shadow, table_image
from .tasks import VideoPlan

Box = tuple[float, float, float, float]


def _minjerk(t: float) -> float:
    return t * t * t * (10 - 15 * t + 6 * t * t)


def _clip_box(b, w: int, h: int) -> list[float] | None:
    x0, y0, x1, y1 = max(b[0], 0.0), max(b[1], 0.0), min(b[2], w - 1.0), min(b[3], h - 1.0)
    if x1 - x0 < 1 or y1 - y0 < 1:
        return None
    return [round(x0, 1), round(y0, 1), round(x1, 1), round(y1, 1)]


def _union(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]


class Renderer:
    """Renders one planned video; `background(i)` is the bare table at frame i (for tests)."""

    def __init__(self, plan: VideoPlan):
        self.plan = plan
        sc = plan.scene
        self.table = table_image(sc, plan.seed)
        # private copies: playing a plan changes fills, and a plan must replay to the same bytes
        self.objects = [dataclasses.replace(o) for o in plan.objects]
        moving = {plan.phases[i].pour[0] for i in range(len(plan.phases)) if plan.phases[i].pour}
        moving |= {plan.phases[i].pour[1] for i in range(len(plan.phases)) if plan.phases[i].pour}
        moving |= {p.grab for p in plan.phases if p.grab is not None}
        self.dynamic = [o for o in self.objects if o.ident in moving]
        self.static = [o for o in self.objects if o.ident not in moving]
        self.static_boxes: dict[int, Box] = {}
        canvas = self.table.copy()
        p = sc.pad
        for o in sorted(self.objects, key=lambda o: o.y):
            draw_shadow(canvas, o.x + p + sc.light * -0.1 * o.height, o.y + p, o.geom.width * o.height * 0.55,
                        o.height * 0.08)
        for o in sorted(self.static, key=lambda o: o.y):
            box = draw_object(canvas, o, Pose(o.x + p, o.y + p), sc.light)
            self.static_boxes[o.ident] = (box[0] - p, box[1] - p, box[2] - p, box[3] - p)
            self._steam(canvas, o, Pose(o.x + p, o.y + p), 0)
        self.background_static = canvas

    def background(self, frame: int, with_static: bool = False) -> np.ndarray:
        sc = self.plan.scene
        dx, dy = sc.camera_offset(frame)
        src = self.background_static if with_static else self.table
        p = sc.pad
        return src[p + dy:p + dy + sc.height, p + dx:p + dx + sc.width]

    def _steam(self, img, obj, pose: Pose, frame: int) -> None:
        if not obj.substance or obj.fill < 0.05 or not SUBSTANCES[obj.substance][2] or abs(pose.tilt) > 0.3:
            return
        top = transform(obj, pose, np.array([[0.0, -1.05]]))[0]
        u = self.plan.scene.unit
        for k in (-1, 1):
            ys = np.linspace(0, -7 * u, 6)
            xs = k * 1.5 * u + 1.2 * u * np.sin(ys / (2 * u) + frame * 0.25 + k)
            pts = np.stack([top[0] + xs, top[1] + ys], 1)
            cv2.polylines(img, [np.round(pts * ONE).astype(np.int32)], False, (235, 235, 235), 1, cv2.LINE_AA, SHIFT)

    def frames(self) -> Iterator[tuple[np.ndarray, dict]]:
        plan = self.plan
        sc = plan.scene
        rng = np.random.default_rng(plan.seed + 7)  # grains of granular pours
        pos = {a: np.array(p, float) for a, p in plan.start.items()}
        mode = {a: "open" for a in plan.actors}
        held: dict[str, int | None] = {a: None for a in plan.actors}
        grip: dict[str, np.ndarray] = {}
        by_id = {o.ident: o for o in self.objects}
        poses = {o.ident: Pose(o.x, o.y, 0.0, plan.mirror.get(o.ident, False)) for o in self.objects}
        fills = {o.ident: o.fill for o in self.objects}
        subs = {o.ident: o.substance for o in self.objects}
        frame = 0
        for ph in plan.phases:
            p0 = pos[ph.actor].copy()
            p1 = np.array(ph.to)
            n_flow = sum(1 for k in range(ph.n) if self._tilt(ph, k) >= 0.8 * ph.tilt) if ph.pour else 0
            for k in range(ph.n):
                t = (k + 1) / ph.n
                s = _minjerk(t)
                pos[ph.actor] = p0 + (p1 - p0) * s
                if isinstance(plan.actors[ph.actor], Human) and ph.command:
                    pos[ph.actor] = pos[ph.actor] + sc.unit * 0.35 * np.array(
                        [np.sin(frame * 0.31 + 1), np.cos(frame * 0.23)])
                after = t >= ph.switch
                mode[ph.actor] = ph.mode1 if after else ph.mode0
                if ph.grab is not None and after and held[ph.actor] is None:
                    held[ph.actor] = ph.grab
                    o = by_id[ph.grab]
                    grip[ph.actor] = transform(o, Pose(0, 0, 0, poses[o.ident].mirror), np.array([o.geom.grasp]))[0]
                if ph.drop and after and held[ph.actor] is not None:
                    o = by_id[held[ph.actor]]
                    poses[o.ident] = Pose(o.x, o.y, 0.0, poses[o.ident].mirror)
                    held[ph.actor] = None
                stream = None
                for a, ident in held.items():
                    if ident is None:
                        continue
                    o = by_id[ident]
                    tilt = self._tilt(ph, k) if ph.pour and ph.actor == a else 0.0
                    mir = poses[ident].mirror
                    g = transform(o, Pose(0, 0, tilt, mir), np.array([o.geom.grasp]))[0]
                    poses[ident] = Pose(float(pos[a][0] - g[0]), float(pos[a][1] - g[1]), tilt, mir)
                if ph.pour and ph.tilt and self._tilt(ph, k) >= 0.8 * ph.tilt:
                    si, di, amount = ph.pour
                    if fills[si] > 0.005:
                        dq = min(fills[si], amount / max(n_flow, 1))
                        fills[si] -= dq
                        fills[di] = min(0.92, fills[di] + dq * 0.7)
                        subs[di] = subs[si]
                        stream = (si, di)
                img, truth = self._draw(frame, pos, mode, held, poses, fills, subs, stream, rng)
                truth["command"] = ph.command
                truth["action"] = ph.action
                self._target(truth, ph)
                yield img, truth
                frame += 1

    @staticmethod
    def _tilt(ph, k: int) -> float:
        if not ph.tilt:
            return 0.0
        t = (k + 1) / ph.n
        if t < 0.25:
            return ph.tilt * _minjerk(t / 0.25)
        if t > 0.8:
            return ph.tilt * (1 - _minjerk((t - 0.8) / 0.2))
        return ph.tilt

    def _draw(self, frame, pos, mode, held, poses, fills, subs, stream, rng):
        plan = self.plan
        sc = plan.scene
        w, h = sc.width, sc.height
        dx, dy = sc.camera_offset(frame)
        off = np.array([dx, dy], float)
        img = self.background(frame, with_static=True).copy()
        objects = []
        substances = []
        for o in self.static:
            b = self.static_boxes[o.ident]
            box = _clip_box((b[0] - dx, b[1] - dy, b[2] - dx, b[3] - dy), w, h)
            if box:
                objects.append({"id": o.label, "token": o.token, "box": box, "substance": o.substance,
                                "fill": round(o.fill, 3), "held_by": None})
        holders = {ident: a for a, ident in held.items() if ident is not None}
        for o in sorted(self.dynamic, key=lambda o: (o.ident in holders, o.y)):
            pz = poses[o.ident]
            pose = Pose(pz.x - dx, pz.y - dy, pz.tilt, pz.mirror)
            if o.ident in holders:
                lift = max(0.0, o.y - pz.y)
                k = max(0.25, 1 - lift / (0.5 * h))
                draw_shadow(img, o.x - dx, o.y - dy, o.geom.width * o.height * 0.5 * k, o.height * 0.07 * k,
                            0.3 * k)
            o.fill, o.substance = fills[o.ident], subs[o.ident]
            box = draw_object(img, o, pose, sc.light)
            self._steam(img, o, pose, frame)
            cb = _clip_box(box, w, h)
            if cb:
                objects.append({"id": o.label, "token": o.token, "box": cb, "substance": o.substance,
                                "fill": round(o.fill, 3), "held_by": holders.get(o.ident)})
        if stream:
            si, di = stream
            s_o, d_o = self.objects[si], self.objects[di]
            pz = poses[si]
            m = mouth_point(s_o, Pose(pz.x - dx, pz.y - dy, pz.tilt, pz.mirror))
            end = top_centre(d_o) - off
            end[1] = max(end[1], m[1] + 2)
            ts = np.linspace(0, 1, 9)[:, None]
            sgn = -1 if pz.mirror else 1
            pts = m + (end - m) * np.concatenate([ts, ts ** 2], 1) + np.concatenate(
                [sgn * np.sin(ts * np.pi) * sc.unit * 1.2, np.zeros_like(ts)], 1)
            colour, granular, _ = SUBSTANCES[subs[si]]
            edge = tuple(int(c * 0.75) for c in colour)
            if granular:
                for q in range(14):
                    tt = rng.random()
                    c = m + (end - m) * np.array([tt, tt * tt]) + rng.normal(0, sc.unit * 0.5, 2)
                    cv2.circle(img, (int(c[0] * ONE), int(c[1] * ONE)), int(sc.unit * 0.7 * ONE), edge, -1,
                               cv2.LINE_AA, SHIFT)
            else:
                q = np.round(pts * ONE).astype(np.int32)
                cv2.polylines(img, [q], False, edge, max(2, int(sc.unit * 1.4)), cv2.LINE_AA, SHIFT)
                cv2.polylines(img, [q], False, colour, max(1, int(sc.unit * 0.8)), cv2.LINE_AA, SHIFT)
            sb = _clip_box((pts[:, 0].min() - sc.unit, pts[:, 1].min() - sc.unit, pts[:, 0].max() + sc.unit,
                            pts[:, 1].max() + sc.unit), w, h)
            if sb:
                substances.append({"token": subs[si], "box": sb, "kind": "stream", "from": s_o.label,
                                   "to": d_o.label})
        manips = []
        order = sorted(plan.actors, key=lambda a: 0 if a == "wam" else 1)  # the human hand in front
        for a in order:
            spec = plan.actors[a]
            hp = HandPose(tuple(pos[a] - off), mode[a])
            if isinstance(spec, Human):
                moved = Human((spec.entry[0] - dx, spec.entry[1] - dy), spec.skin, spec.sleeve, spec.unit)
                box = draw_human(img, moved, hp)
            else:
                box = draw_wam(img, _shifted(spec, off), hp)
            if box:
                manips.append({"token": a, "box": [round(v, 1) for v in box],
                               "effector": [round(float(pos[a][0] - dx), 1), round(float(pos[a][1] - dy), 1)],
                               "mode": mode[a], "holding": self.objects[held[a]].label if held[a] is not None
                               else None})
        return img, {"frame": frame, "camera_offset": [dx, dy], "objects": objects, "substances": substances,
                     "manipulators": manips}

    def _target(self, truth: dict, ph) -> None:
        truth["target"] = None
        truth["target_box"] = None
        if ph.command is None or ph.target is None:
            return
        if ph.action == "empty_move":
            for m in truth["manipulators"]:
                if m["token"] == ph.target:
                    truth["target"], truth["target_box"] = m["token"], m["box"]
            return
        if ph.action == "pour":
            truth["target"] = ph.target
            streams = [s["box"] for s in truth["substances"] if s["kind"] == "stream"]
            if streams:
                truth["target_box"] = streams[0]
                return
            src = self.objects[ph.pour[0]].label
            for o in truth["objects"]:
                if o["id"] == src:
                    truth["target_box"] = o["box"]
            return
        for o in truth["objects"]:
            if o["id"] == ph.target:
                truth["target"], truth["target_box"] = o["id"], o["box"]


def _shifted(arm: Wam, off: np.ndarray) -> Wam:
    return Wam((arm.base[0] - off[0], arm.base[1] - off[1]), arm.link, arm.unit, arm.side, arm.shell)


def render_video(plan: VideoPlan) -> Iterator[tuple[np.ndarray, dict]]:
    """Frames (BGR uint8) and their ground truth, one pair per frame."""
    return Renderer(plan).frames()
