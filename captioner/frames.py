"""One decoded frame, what every frame source yields (`captioner.stream`, `captioner.bags`).

    Frame(index=0, image=rgb, t=0.0)      # t: seconds on the source's own clock

Its own module so that the sources that need it (stream, bags) import it from below instead of
from each other.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import datetime

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One decoded frame: `image` is (H, W, 3) uint8 RGB, `t` seconds from the stream start on
    the source's own clock (a bag's header stamps, a camera's capture time, index / fps of a file)."""

    index: int
    image: np.ndarray
    t: float
    wallclock: datetime | None = None
    captured: float = field(default_factory=time.perf_counter, compare=False)  # perf_counter at decode
