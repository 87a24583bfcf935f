"""The two manipulators: a human hand and forearm (egocentric) and a WAM-like arm (third person).

    box = draw_human(img, human, HandPose(p=(120, 150), mode="open"))

Both are drawn from a few thick anti-aliased strokes, so a frame costs a handful of cv2 calls.
A pose is the effector point (palm centre / between the gripper fingers) and a hand mode:
`open`, `closed` (holding) or `point` (index finger out). Colours are BGR.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .objects import ONE, SHIFT

Box = tuple[float, float, float, float]


@dataclass
class HandPose:
    p: tuple[float, float]  # effector point, pixels
    mode: str = "open"  # open | closed | point


@dataclass
class Human:
    """A forearm entering the frame at `entry` (a point outside the image)."""

    entry: tuple[float, float]
    skin: tuple[int, int, int]
    sleeve: tuple[int, int, int]
    unit: float  # pixels per 1/100 of the image height


@dataclass
class Wam:
    """A base at the table edge, two long links, a wrist and a three-finger hand."""

    base: tuple[float, float]
    link: float  # length of each of the two main links, pixels
    unit: float
    side: int  # +1: the base is on the left and reaches to the right, -1 the reverse
    shell: tuple[int, int, int] = (214, 214, 208)


def _pt(p) -> tuple[int, int]:
    return int(round(p[0] * ONE)), int(round(p[1] * ONE))


class _Strokes:
    """Draws thick anti-aliased segments and remembers their exact extent (for the box)."""

    def __init__(self, img: np.ndarray):
        self.img = img
        self.lo = np.array([np.inf, np.inf])
        self.hi = np.array([-np.inf, -np.inf])

    def seg(self, a, b, colour, width: float) -> None:
        wd = max(1, int(round(width)))
        cv2.line(self.img, _pt(a), _pt(b), colour, wd, cv2.LINE_AA, SHIFT)
        self.add(a, wd / 2)
        self.add(b, wd / 2)

    def add(self, p, r: float) -> None:
        p = np.asarray(p, float)
        self.lo = np.minimum(self.lo, p - r)
        self.hi = np.maximum(self.hi, p + r)

    def box(self) -> Box | None:
        return _extent(self.lo, self.hi, self.img.shape)


def _extent(lo, hi, shape) -> Box | None:
    """A box clipped to the image; None when nothing of it is in view."""
    x0, y0 = lo
    x1, y1 = hi
    h, w = shape[:2]
    x0, y0, x1, y1 = max(x0, 0.0), max(y0, 0.0), min(x1, w - 1.0), min(y1, h - 1.0)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return float(x0), float(y0), float(x1), float(y1)


def draw_human(img: np.ndarray, man: Human, pose: HandPose) -> Box | None:
    """Draw forearm, palm and fingers; returns the visible box or None when out of view."""
    u = man.unit
    e = np.asarray(man.entry, float)
    p = np.asarray(pose.p, float)
    d = p - e
    d = d / (np.linalg.norm(d) + 1e-9)
    n = np.array([-d[1], d[0]])
    wrist = p - d * 5.5 * u
    outline = tuple(int(c * 0.7) for c in man.skin)
    st = _Strokes(img)
    st.seg(e, e + (wrist - e) * 0.55, man.sleeve, 8.6 * u)
    st.seg(e + (wrist - e) * 0.5, wrist, outline, 6.8 * u)
    st.seg(e + (wrist - e) * 0.5, wrist, man.skin, 6.0 * u)
    ang = float(np.degrees(np.arctan2(d[1], d[0])))
    centre = p - d * 1.0 * u
    axes = (int(4.6 * u * ONE), int(3.9 * u * ONE))
    cv2.ellipse(img, _pt(centre), axes, ang, 0, 360, outline, -1, cv2.LINE_AA, SHIFT)
    cv2.ellipse(img, _pt(centre), (int(axes[0] * 0.9), int(axes[1] * 0.9)), ang, 0, 360, man.skin, -1,
                cv2.LINE_AA, SHIFT)
    st.add(centre, 4.6 * u)
    tips = []
    fw = 1.5 * u
    if pose.mode == "open":
        for k, spread in enumerate((-0.35, -0.12, 0.1, 0.3)):
            base = centre + d * 3.2 * u + n * (k - 1.5) * 1.6 * u
            dirv = d * np.cos(spread) + n * np.sin(spread)
            tip = base + dirv * 4.8 * u
            st.seg(base, tip, outline, fw + 0.6)
            st.seg(base, tip, man.skin, fw)
            tips.append(tip)
        thumb = centre - n * 4.0 * u + d * 2.5 * u
        st.seg(centre - n * 2.5 * u, thumb, man.skin, fw * 1.2)
        tips.append(thumb)
    else:
        # curled fingers: knuckles in a row, the index out when pointing
        for k in range(4):
            base = centre + d * 3.0 * u + n * (k - 1.5) * 1.5 * u
            if pose.mode == "point" and k == 1:
                tip = base + d * 8.5 * u
            else:
                tip = base + d * 1.8 * u - n * 0.6 * u
            st.seg(base, tip, outline, fw + 0.6)
            st.seg(base, tip, man.skin, fw)
            tips.append(tip)
        thumb = centre - n * 3.4 * u + d * 2.2 * u
        st.seg(centre - n * 2.5 * u, thumb, man.skin, fw * 1.2)
        tips.append(thumb)
    return st.box()


def wam_joints(arm: Wam, p: tuple[float, float], approach: float = 0.25) -> list[np.ndarray]:
    """Base, shoulder, elbow, wrist and effector points for an effector at `p` (planar IK, elbow up)."""
    u = arm.unit
    b = np.asarray(arm.base, float)
    s = b + np.array([0.0, -14.0 * u])
    p = np.asarray(p, float)
    a = np.array([arm.side * 1.0, approach])
    a = a / np.linalg.norm(a)
    w = p - a * 7.0 * u
    v = w - s
    dist = float(np.clip(np.linalg.norm(v), 1e-3, 2 * arm.link * 0.999))
    base_ang = np.arctan2(v[1], v[0])
    bend = np.arccos(np.clip(dist / (2 * arm.link), -1.0, 1.0))
    # elbow up: the solution whose elbow lies higher in the image
    cands = [s + arm.link * np.array([np.cos(base_ang + sgn * bend), np.sin(base_ang + sgn * bend)])
             for sgn in (-1, 1)]
    elbow = min(cands, key=lambda q: q[1])
    wrist = s + v / (np.linalg.norm(v) + 1e-9) * dist
    return [b, s, elbow, wrist, p]


def draw_wam(img: np.ndarray, arm: Wam, pose: HandPose) -> Box | None:
    """Draw the arm reaching its effector to `pose.p`; returns the visible box."""
    u = arm.unit
    b, s, elbow, wrist, p = wam_joints(arm, pose.p)
    h = img.shape[0]
    shell = arm.shell
    edge = tuple(int(c * 0.55) for c in shell)
    st = _Strokes(img)
    st.add(b + np.array([-7 * u, 0]), 0)
    st.add(np.array([b[0] + 7 * u, h + 5.0]), 0)
    cv2.rectangle(img, _pt(b + np.array([-7 * u, 0])), _pt(np.array([b[0] + 7 * u, h + 5.0])), (60, 60, 64), -1,
                  cv2.LINE_AA, SHIFT)
    st.seg(b, s, (70, 70, 74), 12 * u)
    for a0, a1, wd in ((s, elbow, 7.5 * u), (elbow, wrist, 6.0 * u)):
        st.seg(a0, a1, edge, wd + 1.2)
        st.seg(a0, a1, shell, wd)
    for j, r in ((s, 5.5), (elbow, 4.5), (wrist, 3.6)):
        cv2.circle(img, _pt(j), int(r * u * ONE), (35, 35, 38), -1, cv2.LINE_AA, SHIFT)
        st.add(j, r * u)
    a = p - wrist
    a = a / (np.linalg.norm(a) + 1e-9)
    n = np.array([-a[1], a[0]])
    palm = wrist + a * 4.2 * u
    st.seg(wrist, palm, (55, 55, 60), 6.5 * u)
    spread = 0.65 if pose.mode == "open" else 0.12
    tips = []
    for sgn in (-1, 1):
        root = palm + n * sgn * 2.4 * u
        knuckle = root + (a * np.cos(spread) + n * sgn * np.sin(spread)) * 3.5 * u
        tip = knuckle + a * 3.2 * u - n * sgn * (0.0 if pose.mode == "open" else 1.4 * u)
        st.seg(root, knuckle, (45, 45, 50), 1.8 * u)
        st.seg(knuckle, tip, (45, 45, 50), 1.6 * u)
        tips.append(tip)
    return st.box()
