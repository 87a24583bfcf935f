"""The attention video: every frame with its clip's spatial attention laid over it and the caption below.

    with AttentionVideo(Path("out.mp4"), fps=30) as video:
        for clip in caption_stream(source, model, keep_images=True):
            video.write(clip)

As in the paper's figures: the H x W attention of the frame's encoder step, upsampled to the frame
and drawn as a heat map, the caption and its confidence on a band at the bottom. Overlapping clips
share frames; each frame is written once, with the first clip that covers it (the later ones write
only their new frames). Written to a hidden temporary file and renamed on close, so a stopped run
leaves a playable video of the frames written so far, never half a file under the final name.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rsk.clip import ClipObservation
from rsk.errors import UsageError, VideoError

FOURCC = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "MJPG"}
ALPHA = 0.45  # weight of the heat map over the frame


def overlay(image: np.ndarray, attention: np.ndarray | None, text: str, note: str = "") -> np.ndarray:
    """One RGB frame (H, W, 3) with a (h, w) attention map and the caption -> BGR frame for the writer."""
    import cv2

    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    height, width = bgr.shape[:2]
    if attention is not None:
        att = attention.astype(np.float32)
        att = (att - att.min()) / max(float(att.max() - att.min()), 1e-12)  # (h, w) in [0, 1]
        heat = cv2.resize(att, (width, height), interpolation=cv2.INTER_CUBIC)
        heat = cv2.applyColorMap(np.clip(heat * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_JET)
        bgr = cv2.addWeighted(bgr, 1 - ALPHA, heat, ALPHA, 0)
    scale = max(0.4, width / 1000)
    text_width = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]
    if text_width > width - 16:  # a long caption shrinks to fit the frame
        scale *= (width - 16) / text_width
    thick = max(1, int(round(scale * 2)))
    band = int(44 * scale) + 8
    bgr[height - band :] = (bgr[height - band :] * 0.35).astype(np.uint8)
    cv2.putText(bgr, text, (8, height - band // 2 + int(8 * scale)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                (255, 255, 255), thick, cv2.LINE_AA)
    if note:
        cv2.putText(bgr, note, (8, int(24 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale * 0.7,
                    (255, 255, 255), max(1, thick - 1), cv2.LINE_AA)
    return bgr


class AttentionVideo:
    """Writes captioned clips (from `caption_stream(..., keep_images=True)`) as an annotated video."""

    def __init__(self, path: Path, fps: float):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in FOURCC:
            raise UsageError(f"{path}: attention video must end in one of {', '.join(sorted(FOURCC))}")
        self.fps = float(fps)
        self.fourcc = FOURCC[suffix]
        self.tmp = self.path.with_name(f".{self.path.stem}.{os.getpid()}.tmp{suffix}")
        self._writer = None
        self.frames_written = 0

    def _open(self, width: int, height: int):
        import cv2

        self.path.parent.mkdir(parents=True, exist_ok=True)
        writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*self.fourcc), self.fps, (width, height))
        if not writer.isOpened():
            raise VideoError(f"{self.path}: OpenCV cannot write {self.fourcc} video here; try an .avi path")
        return writer

    def write(self, clip: ClipObservation) -> None:
        """Write the clip's frames that no earlier clip wrote, each with its own attention map."""
        if not clip.frames or clip.frames[0].image is None:
            raise ValueError("the attention video needs the frames: caption_stream(..., keep_images=True)")
        label = clip.text or "(no caption)"
        maps = clip.maps
        for pos in range(clip.new_from, len(clip.frames)):
            frame = clip.frames[pos]
            att = maps[pos] if maps is not None and pos < len(maps) else None
            note = f"clip {clip.index}  frame {frame.index}  t={frame.t:.2f}s  p={clip.confidence:.2f}"
            bgr = overlay(frame.image, att, label, note)
            if self._writer is None:
                self._writer = self._open(bgr.shape[1], bgr.shape[0])
            self._writer.write(bgr)
            self.frames_written += 1

    def close(self) -> None:
        """Finish the file and move it to its name (nothing is written when no clip came)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            os.replace(self.tmp, self.path)

    def __enter__(self) -> AttentionVideo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
