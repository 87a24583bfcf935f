"""One clip observation: what the captioner says about one clip of a stream, on the stream's own clock.

    for clip in caption_stream(source, model):        # rsk.captioner.pipeline yields these
        print(clip.start, clip.end, clip.text)         # rsk.kb.graph.recorder.record stores them

The record both halves of rsk share: `rsk.captioner` produces it (and never imports `rsk.kb`),
`rsk.kb` records it into a dynamic graph (and never imports torch), so it lives here, beside
`rsk.errors`, with nothing but the standard library. `ClipStream` is what a caption run hands the
recorder: an iterable of observations that also says where it comes from.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Iterator, Protocol, runtime_checkable

MAX_FPS = 1000  # frames per second: a faster rate (`rsk caption --fps`, a labels file's `fps`) is a typo


@dataclass(frozen=True)
class WordSense:
    """What one word of a caption stands for: an ontology class (IRI) and how sure the recogniser is."""

    word: str
    term: str | None  # the class IRI, or None when no class has enough evidence
    confidence: float  # in [0, 1]


@dataclass(frozen=True)
class ClipObservation:
    """One captioned clip of a stream.

    start and end are the stream times, in seconds, of the clip's first and last frame, taken
    from the source's own clock: a bag's header stamps, a camera's capture time, index / fps for
    a video file. They are not start_frame / fps: a stream that stalls or drops frames has gaps
    that only the frames' own times show.
    """

    index: int  # k: 0 for the first clip of the stream
    start_frame: int  # index of the first frame in the stream
    end_frame: int  # index of the last frame (inclusive)
    start: float  # stream time of the first frame, s
    end: float  # stream time of the last frame, s
    fps: float  # the source's nominal frame rate
    tokens: tuple[str, ...]  # the caption's words
    probs: tuple[float, ...]  # each word's probability
    wallclock_start: datetime | None = None  # wall clock of the first frame, when the source knows it
    wallclock_end: datetime | None = None
    attention: str | None = None  # where this clip's attention maps are, e.g. `att.mp4#t=1.500,2.467`
    words: tuple[WordSense, ...] | None = None  # per word, the ontology class it stands for (when known)
    # How like the model's training frames the clip looks, 0..1 (rsk.captioner.familiarity), when known.
    familiarity: float | None = None
    # The probability that the whole caption is right, when something estimated it (grounding); else
    # `confidence` is the geometric mean of the word probabilities.
    sentence_confidence: float | None = None
    # Who chose the words: "model" (the captioner's own) or "perception" (measured, named by the
    # ontology: rsk.kb.ontology.grounding); None before grounding.
    named_by: str | None = None
    # What the agent is about to act on, in the model's words: (action word, object word, probability)
    # for each action asked (`<agent> grasp ...`, `<agent> point ...`); empty where the clip looks
    # unfamiliar to the model or the model was not asked.
    anticipation: tuple[tuple[str, str, float], ...] = ()
    # False where the clip's frames showed no scene at all (blank or noise: a covered lens, a dead camera;
    # rsk.captioner.pipeline.no_picture); its familiarity and confidence are then 0.
    picture: bool = True
    # In-process only, never recorded: perf_counter times for latency, the attention maps
    # ((T, H, W) numpy array) and, when asked for, the window's frames with their images.
    captured: float | None = field(default=None, compare=False)  # when the last frame was decoded
    captioned: float | None = field(default=None, compare=False)  # when the caption was ready
    maps: Any = field(default=None, compare=False, repr=False)
    frames: tuple = field(default=(), compare=False, repr=False)
    new_from: int = field(default=0, compare=False)  # frames[new_from:] are new to this clip
    scene: Any = field(default=None, compare=False, repr=False)  # what perception measured (perception.scene)

    def __post_init__(self) -> None:
        if len(self.probs) != len(self.tokens):
            raise ValueError(f"clip {self.index}: {len(self.tokens)} words but {len(self.probs)} probabilities")
        if self.end_frame < self.start_frame:
            raise ValueError(f"clip {self.index}: frames {self.start_frame}..{self.end_frame} run backwards")
        if self.words is not None and len(self.words) != len(self.tokens):
            raise ValueError(f"clip {self.index}: {len(self.tokens)} words but {len(self.words)} word senses")

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    @property
    def confidence(self) -> float:
        """The estimated probability that the caption is right when one was made (`sentence_confidence`),
        else the geometric mean of the word probabilities (0.0 for an empty caption)."""
        if self.sentence_confidence is not None:
            return self.sentence_confidence
        if not self.probs:
            return 0.0
        return float(math.exp(sum(math.log(max(p, 1e-12)) for p in self.probs) / len(self.probs)))


@runtime_checkable
class ClipStream(Protocol):
    """A caption run's clips as they come, and what the recorder writes about the run."""

    source: str  # what was captioned (a path, a camera index, a URL)
    fps: float  # the source's nominal frame rate
    model: str | None  # the model's IRI (`urn:rsk:model:<sha256 prefix>`), if known
    frames: int  # frames read so far
    dropped: int  # frames dropped to keep real time

    def __iter__(self) -> Iterator[ClipObservation]: ...

    def close(self) -> None: ...
