"""A model's real clips judged by the step that holds each one, as `rsk episodes` smooths them.

    from rsk.kb.evaluation.steps import smoothed_run
    report = score_runs(videos, [run, smoothed_run(run)])   # the clips, and the same clips as steps

Each video's clips become observations (their sentence, word probabilities and confidence), the task
grammar's decoder smooths them into steps over the whole video (rsk.kb.episodes.decoder.decode, what
`rsk episodes` and `rsk caption`'s step layer write), and every clip is then judged by the sentence of
its step: a flicker inside a pour is scored as the pour, a `move` before any grasp as the grasp the
grammar requires. The clip keeps its frames and times; its confidence is its step's (the mean, over
the step's clips, of the confidence of the clips that said the step's sentence, 0 for the others).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

from rsk.kb.episodes.decoder import decode, observation
from rsk.kb.episodes.grammar import TaskGrammar

STEPS_SUFFIX = ", smoothed steps"


@dataclass(frozen=True)
class StepClip:
    """A captioned clip whose text and confidence are its step's (rsk.kb.evaluation.judge.CaptionedClip)."""

    video: str
    start_frame: int
    end_frame: int
    end_seconds: float
    text: str
    confidence: float
    clip_text: str  # what the clip itself said


@dataclass
class StepRun:
    """A model run (rsk.kb.evaluation.judge.ModelRun) with every clip replaced by its step."""

    name: str
    checkpoint: str
    clips: list[StepClip] = field(default_factory=list)
    vocabulary: tuple[str, ...] | None = None


def smoothed_run(run, grammar: TaskGrammar | None = None) -> StepRun:
    """`run` (a ModelRun whose clips have `start_seconds` and `probs`, as rsk.captioner.videos.VideoRun's
    do) with each clip judged by its smoothed step. Videos are smoothed one by one, in clip order."""
    grammar = grammar or TaskGrammar.load()
    out = StepRun(f"{run.name}{STEPS_SUFFIX}", run.checkpoint, vocabulary=getattr(run, "vocabulary", None))
    for clips in _videos(run.clips):
        obs = [observation(c.text, float(c.start_seconds), float(c.end_seconds), list(getattr(c, "probs", ()) or ()) or None,
                           float(c.confidence)) for c in clips]
        step_of: dict[int, tuple[str, float]] = {}
        for step in decode(obs, grammar):
            for k in range(step.first, step.last + 1):
                step_of[k] = (step.key.sentence, step.confidence)
        for k, c in enumerate(clips):
            text, confidence = step_of.get(k, (c.text, float(c.confidence)))
            out.clips.append(StepClip(c.video, c.start_frame, c.end_frame, float(c.end_seconds), text,
                                      float(confidence), c.text))
    return out


def _videos(clips: Sequence) -> list[list]:
    """The clips grouped by video, videos in the order they first appear, clips in time order."""
    groups: dict[str, list] = {}
    for c in clips:
        groups.setdefault(str(c.video), []).append(c)
    return [sorted(g, key=lambda c: (c.end_seconds, c.start_frame)) for g in groups.values()]
