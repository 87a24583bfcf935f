"""Contact sheets: a grid of frames (rows: videos, columns: moments) with boxes and commands drawn.

    python -m rsk.captioner.synth.sheet docs/images    # writes contact_sheet_<split>.png per split
"""
from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from .render import Renderer
from .tasks import SPLITS, plan_video

MOMENTS = (0.12, 0.3, 0.48, 0.62, 0.8)


def contact_sheet(split: str, videos: int = 3, seed: int = 0, width: int = 320, height: int = 240,
                  boxes: bool = True) -> np.ndarray:
    """Frames at fixed moments of the first `videos` videos of a split (BGR); the target box in red."""
    rows = []
    for i in range(videos):
        plan = plan_video(split, i, seed, width, height)
        picks = {int(plan.n_frames * m) for m in MOMENTS}
        row = []
        for k, (img, truth) in enumerate(Renderer(plan).frames()):
            if k not in picks:
                continue
            img = img.copy()
            if boxes:
                for item in truth["objects"] + truth["manipulators"]:
                    x0, y0, x1, y1 = (int(round(v)) for v in item["box"])
                    cv2.rectangle(img, (x0, y0), (x1, y1), (90, 200, 90), 1)
                if truth["target_box"]:
                    x0, y0, x1, y1 = (int(round(v)) for v in truth["target_box"])
                    cv2.rectangle(img, (x0, y0), (x1, y1), (40, 40, 230), 2)
            text = truth["command"] or "(unannotated)"
            cv2.rectangle(img, (0, 0), (width, 14), (255, 255, 255), -1)
            cv2.putText(img, text, (3, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.32, (0, 0, 0), 1, cv2.LINE_AA)
            row.append(img)
        rows.append(np.hstack(row))
    return np.vstack(rows)


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path("docs/images")
    out.mkdir(parents=True, exist_ok=True)
    for split in SPLITS:
        cv2.imwrite(str(out / f"contact_sheet_{split}.png"), contact_sheet(split), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
