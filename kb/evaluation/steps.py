"""A model's real clips judged by the step that holds each one, as `rsk episodes` smooths them.

    from rsk.kb.evaluation.steps import smoothed_run
    report = score_runs(videos, [run, smoothed_run(run)])   # the clips, and the same clips as steps

Each video's clips become observations (their sentence, word probabilities and confidence), the task
grammar's decoder smooths them into steps over the whole video (rsk.kb.episodes.decoder.decode, what
`rsk episodes` and `rsk caption`'s step layer write), and every clip is then judged by the sentence of
its step: a flicker inside a pour is scored as the pour, a `move` before any grasp as the grasp the
grammar requires. The clip keeps its frames and times; its confidence is its step's (the mean, over
the step's clips, of the confidence of the clips that said the step's sentence, 0 for the others).

Each step also keeps what `rsk episodes` expects next after it (from the steps up to it), and
`score_next_steps` judges that against the labelled segment after the one the step overlaps most, as
benchmarks/bench_episodes.py scores "next step per smoothed step" on the synthetic videos.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from rsk.kb.episodes.decoder import decode, expect_next, observation
from rsk.kb.episodes.episode import HISTORY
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


@dataclass(frozen=True)
class StepExpectation:
    """One smoothed step of a video (seconds) and the step expected after it (None: nothing expected)."""

    video: str
    start: float
    end: float
    sentence: str
    expected: str | None
    probability: float


@dataclass
class StepRun:
    """A model run (rsk.kb.evaluation.judge.ModelRun) with every clip replaced by its step."""

    name: str
    checkpoint: str
    clips: list[StepClip] = field(default_factory=list)
    vocabulary: tuple[str, ...] | None = None
    steps: list[StepExpectation] = field(default_factory=list)


@dataclass(frozen=True)
class NextSteps:
    """How often a run's expected next step was the labelled one (its agent's kind and its action)."""

    scored: int  # steps with a labelled segment after the one they overlap most
    right: int   # kind and action right
    action_right: int


def smoothed_run(run, grammar: TaskGrammar | None = None) -> StepRun:
    """`run` (a ModelRun whose clips have `start_seconds` and `probs`, as rsk.captioner.videos.VideoRun's
    do) with each clip judged by its smoothed step. Videos are smoothed one by one, in clip order."""
    grammar = grammar or TaskGrammar.load()
    out = StepRun(f"{run.name}{STEPS_SUFFIX}", run.checkpoint, vocabulary=getattr(run, "vocabulary", None))
    for clips in _videos(run.clips):
        obs = [observation(c.text, float(c.start_seconds), float(c.end_seconds), list(getattr(c, "probs", ()) or ()) or None,
                           float(c.confidence)) for c in clips]
        step_of: dict[int, tuple[str, float]] = {}
        steps = decode(obs, grammar)
        agents = list(dict.fromkeys(s.key.agent for s in steps if s.key.agent))
        for i, step in enumerate(steps):
            for k in range(step.first, step.last + 1):
                step_of[k] = (step.key.sentence, step.confidence)
            nxt = expect_next(steps[max(0, i + 1 - HISTORY): i + 1], grammar, agents)  # as build_episode does
            out.steps.append(StepExpectation(str(clips[0].video), step.start, step.end, step.key.sentence,
                                             None if nxt is None else nxt.key.sentence,
                                             0.0 if nxt is None else float(nxt.probability)))
        for k, c in enumerate(clips):
            text, confidence = step_of.get(k, (c.text, float(c.confidence)))
            out.clips.append(StepClip(c.video, c.start_frame, c.end_frame, float(c.end_seconds), text,
                                      float(confidence), c.text))
    return out


def score_next_steps(videos: Sequence, run: StepRun, taxonomy=None) -> NextSteps:
    """Each step's expectation against the labelled segment after the one it overlaps most (steps that
    overlap none, or the last segment, are not scored), judged as a caption is (rsk.kb.evaluation.judge:
    the agent's kind, and the action's class)."""
    from rsk.kb.evaluation.judge import Taxonomy, judge

    taxonomy = taxonomy or Taxonomy.default()
    by_path = {str(v.path): v for v in videos}
    scored = right = action_right = 0
    for step in run.steps:
        video = by_path.get(str(Path(step.video).resolve()))
        if video is None:
            continue
        overlap = [max(0.0, min(step.end, s.to_s) - max(step.start, s.from_s)) for s in video.segments]
        if not overlap:
            continue
        g = max(range(len(overlap)), key=overlap.__getitem__)
        if overlap[g] <= 0 or g + 1 >= len(video.segments):
            continue
        scored += 1
        if step.expected is None:
            continue
        j = judge(video.segments[g + 1].command, step.expected, taxonomy)
        right += bool(j.kind and j.action)
        action_right += bool(j.action)
    return NextSteps(scored, right, action_right)


def _videos(clips: Sequence) -> list[list]:
    """The clips grouped by video, videos in the order they first appear, clips in time order."""
    groups: dict[str, list] = {}
    for c in clips:
        groups.setdefault(str(c.video), []).append(c)
    return [sorted(g, key=lambda c: (c.end_seconds, c.start_frame)) for g in groups.values()]
