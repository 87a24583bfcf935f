"""Captions of real clips judged against hand labels, field by field, through the ontology.

    videos = read_labels(Path("labels.jsonl"))
    report = score_runs(videos, [run], taxonomy=Taxonomy.default())   # run: a model's captioned clips
    report.rows[0].action                                                # share of clips with the right action

A labels file has one JSON object per video: `clip` (a path relative to the labels file) and
`segments`, a list of `{from_s, to_s, command}` in the command language. A clip is labelled, as the
paper labels clips, by the segment holding its last frame (`from_s <= t < to_s`, the last segment
closed at its end); a clip whose last frame is past the last segment, or in a gap between
segments, is dropped and counted.

Each captioned clip is judged on:
- the manipulator's kind, human or robot: a word the ontology places under `HumanHand` is human,
  under another `Manipulator` class a robot, and any other manipulator word it lacks (`franka`
  while the ontology has no Franka class) a robot; scored as balanced accuracy over the two kinds;
- the named arm, on clips whose label names a specific arm (a class below `RobotArm`, or a word the
  ontology lacks): right when the prediction names that class or a subclass of it, so a generic
  `robot` or `robot_arm` for a `franka` label is right as a kind and wrong as an arm;
- the action (its ontology class: `move` and `empty_move` differ);
- the acted-on object (the patient of grasp/hold/move/release/point/intend, the source of a pour,
  none for empty_move and none), on clips whose label names one: the exact class; hierarchical
  precision/recall/F1 over the class and its named superclasses (Kiritchenko et al.); and a coarse
  group a user would accept (`COARSE`: bottle, cup or mug, kettle, pot or lid, bowl), reached by
  the taxonomy, so `glass_mug` and `paper_cup` are both "cup or mug" because of `rs:Mug`/`rs:Cup`;
- the whole sentence: the manipulator's kind and every word after it equal to the label's
  (so `robot move centric_mug` is right for `ur_arm move centric_mug`);
- calibration: the clip confidence against "whole sentence right" (ECE over equal-width bins,
  AUROC of right against wrong clips).
Words are tied to classes by exact label or name only (no close matching): a word the ontology
lacks is compared as a word.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from rdflib import OWL, Graph, URIRef

from rsk.clip import MAX_FPS
from rsk.errors import DatasetError, ParseError, UsageError
from rsk.kb.evaluation.metrics import (
    NAN,
    accuracy,
    auroc,
    balanced_accuracy,
    calibration_bins,
    expected_calibration_error,
    hierarchical_prf,
)
from rsk.kb.ontology.command import ACTIONS, KEYWORDS, parse
from rsk.kb.ontology.index import Ontology
from rsk.kb.ontology.linking import Linker
from rsk.kb.ontology.terms import RS
from rsk.kb.resources import ONTOLOGY_NS

HUMAN, ROBOT = "human", "robot"
BASELINE = "robot move centric_mug"
ECE_BINS = 10

# Coarse object groups, each the union of the ontology classes named (IRIs under rs:); a group's
# classes that the ontology lacks are left out, so the groups follow the ontology as it grows.
COARSE: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("bottle", ("Bottle",)),
    ("cup or mug", ("Cup", "Mug")),
    ("kettle", ("WaterKettle", "Kettle", "Teapot", "WateringCan")),  # the labels' word for all three
    ("pot or lid", ("Pot", "Lid", "PotLid")),
    ("bowl", ("Bowl",)),
)
_ACTION_WORD = {term: word for word, (term, _) in ACTIONS.items()}


# --- labels ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Segment:
    from_s: float
    to_s: float
    command: str


@dataclass(frozen=True)
class LabelledVideo:
    """One line of a labels file: the video and its labelled segments, in time order."""

    clip: str  # as written in the file
    path: Path  # resolved against the labels file's folder
    segments: tuple[Segment, ...]
    manipulator: str = ""
    line: int = 0
    fps: float | None = None  # the rate the segments were timed at, where the file states one

    def rate(self, decoded: float) -> float | None:
        """The rate to read the video at: the labels' where it differs from the `decoded` file's beyond
        rounding (1 %: a GIF's frame delays, an image folder's assumed 30 fps), else None (the file's)."""
        return self.fps if self.fps is not None and abs(self.fps - decoded) > 0.01 * self.fps else None

    def segment_at(self, t: float) -> Segment | None:
        """The segment holding time t (from_s <= t < to_s; the last one also holds its end)."""
        for i, seg in enumerate(self.segments):
            last = i == len(self.segments) - 1
            if seg.from_s <= t < seg.to_s or (last and t == seg.to_s):
                return seg
        return None


def read_labels(path: Path) -> list[LabelledVideo]:
    """Read a labels file (JSON lines); DatasetError names the line and what is wrong with it."""
    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            raise DatasetError(f"{path}: not a regular file (a labels file is JSON lines: clip, segments)")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such labels file (JSON lines: clip, segments)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: cannot read the labels file ({exc})") from None
    linker = Linker.default()
    videos: list[LabelledVideo] = []
    seen: dict[Path, int] = {}
    for number, raw in enumerate(text.splitlines(), 1):
        if not raw.strip():
            continue
        where = f"{path}:{number}"
        try:
            record = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{where}: not JSON ({exc.msg}, column {exc.colno}); one object per line") from None
        except RecursionError:
            raise DatasetError(f"{where}: JSON nested too deeply to be a label; one flat object per line") from None
        if not isinstance(record, dict):
            raise DatasetError(f"{where}: expected a JSON object with 'clip' and 'segments'")
        clip = record.get("clip")
        if not isinstance(clip, str) or not clip.strip() or "\x00" in clip:
            raise DatasetError(f"{where}: no 'clip' (the video's path, relative to the labels file)")
        # a labels file is read like any input: the videos it names lie in its own folder (their frames
        # end up in the contact sheet and the page), and are files, not a device or a pipe that never ends
        folder = Path(os.path.abspath(path.parent))  # lexically: a link the folder's owner made is theirs
        if not Path(os.path.normpath(folder / clip)).is_relative_to(folder):
            raise DatasetError(f"{where}: clip {clip} lies outside the labels file's folder ({folder}); "
                               "keep the videos beside or under it")
        video = (path.parent / clip).resolve()
        if not video.exists():
            raise DatasetError(f"{where}: clip {clip} not found at {video} (paths are relative to the labels file)")
        if not video.is_file():
            raise DatasetError(f"{where}: clip {clip} is not a regular file")
        if video in seen:
            raise DatasetError(f"{where}: clip {clip} is labelled twice (also on line {seen[video]})")
        seen[video] = number
        segments = record.get("segments")
        if not isinstance(segments, list) or not segments:
            raise DatasetError(f"{where}: 'segments' must be a non-empty list of {{from_s, to_s, command}}")
        parsed: list[Segment] = []
        for k, seg in enumerate(segments, 1):
            try:
                start, end, command = float(seg["from_s"]), float(seg["to_s"]), str(seg["command"])
            except (TypeError, KeyError, ValueError):
                raise DatasetError(f"{where}: segment {k} needs numbers from_s, to_s and a command") from None
            if not (math.isfinite(start) and math.isfinite(end)) or end <= start:
                raise DatasetError(f"{where}: segment {k} ends at {end} s, not after its start {start} s")
            if parsed and start < parsed[-1].to_s:
                raise DatasetError(f"{where}: segment {k} starts at {start} s, before segment {k - 1} ends "
                                   f"({parsed[-1].to_s} s); segments must be in time order without overlap")
            try:
                parse(command, linker)
            except ParseError as exc:
                raise DatasetError(f"{where}: segment {k}: {exc}") from None
            parsed.append(Segment(start, end, " ".join(command.lower().split())))
        videos.append(LabelledVideo(clip, video, tuple(parsed), str(record.get("manipulator", "")), number,
                                    _rate(record.get("fps"), where)))
    if not videos:
        raise DatasetError(f"{path}: no labelled clips in the file")
    return videos


def _rate(value: object, where: str) -> float | None:
    """A label's optional `fps`: frames per second, above 0 and at most MAX_FPS."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= MAX_FPS:
        raise DatasetError(f"{where}: 'fps' is {json.dumps(value)[:40]}; give the video's frames per second, "
                           f"a number above 0 and at most {MAX_FPS}, or leave it out")
    return float(value)


# --- the taxonomy ---------------------------------------------------------------------------------

class Taxonomy:
    """Words -> ontology classes (exact links only) and each class's named superclasses."""

    def __init__(self, graph: Graph):
        self.graph = graph
        self.linker = Linker.for_graph(graph)
        self.onto = Ontology.of(graph)  # the one hierarchy index (rsk.kb.ontology.index)
        self._ancestors: dict[URIRef, frozenset[URIRef]] = {}
        known = set(graph.subjects())
        ns = ONTOLOGY_NS
        self.human = URIRef(ns + "HumanHand")
        self.manipulator = URIRef(ns + "Manipulator")
        self.robot_arm = URIRef(ns + "RobotArm")
        self.coarse_groups: tuple[tuple[str, frozenset[URIRef]], ...] = tuple(
            (name, frozenset(URIRef(ns + c) for c in classes if URIRef(ns + c) in known)) for name, classes in COARSE)

    @classmethod
    def default(cls) -> Taxonomy:
        from rsk.kb.ontology.knowledge import load_graph

        return cls(load_graph(None))

    def term(self, word: str | None) -> URIRef | None:
        if not word:
            return None
        link = self.linker.link(word)
        return link.term if link.method == "exact" else None

    def ancestors(self, term: URIRef) -> frozenset[URIRef]:
        """The class and every told named superclass (subClassOf, equivalents, intersection parts,
        transitively, as the ontology index reads them), owl:Thing left out."""
        hit = self._ancestors.get(term)
        if hit is None:
            hit = self._ancestors[term] = frozenset({term, *(self.onto.ancestors(term) - {OWL.Thing})})
        return hit

    def classes(self, word: str | None) -> frozenset:
        """The set hierarchical scores compare: the word's class and its superclasses; a word the
        ontology lacks stands for itself alone; no word, the empty set."""
        if not word:
            return frozenset()
        term = self.term(word)
        return self.ancestors(term) if term is not None else frozenset({word})

    def kind(self, word: str | None) -> str | None:
        """human, robot, or None when the word is no manipulator (an object, or no word)."""
        if not word:
            return None
        term = self.term(word)
        if term is None:
            return ROBOT  # a manipulator word the ontology lacks (franka, xarm7): only arms are missing
        up = self.ancestors(term)
        if self.human in up:
            return HUMAN
        return ROBOT if self.manipulator in up else None

    def names_arm(self, word: str | None) -> bool:
        """Whether a robot word names a specific arm (not `robot_arm`, `manipulator` or the like)."""
        if self.kind(word) != ROBOT:
            return False
        term = self.term(word)
        return term is None or (term != self.robot_arm and term not in self.ancestors(self.robot_arm))

    def same_or_below(self, predicted: str | None, label: str | None) -> bool:
        """The prediction names the label's class or a subclass of it (words compare as words)."""
        if not predicted or not label:
            return False
        p, t = self.term(predicted), self.term(label)
        if p is not None and t is not None:
            return t in self.ancestors(p)
        return predicted == label

    def coarse(self, word: str | None) -> str | None:
        if not word:
            return None
        term = self.term(word)
        if term is None:
            return None
        up = self.ancestors(term)
        for name, classes in self.coarse_groups:
            if up & classes:
                return name
        return None


# --- one clip -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Fields:
    """What a sentence says, field by field; `parsed` is False when the grammar rejected it and the
    fields were read word by word (manipulator first, the first action word, the word after it)."""

    manipulator: str | None
    action: URIRef | None
    object: str | None
    words: tuple[str, ...]
    parsed: bool = True

    @property
    def action_word(self) -> str | None:
        return _ACTION_WORD.get(self.action) if self.action is not None else None


def read_fields(sentence: str, linker: Linker | None = None) -> Fields:
    words = tuple(sentence.lower().split())
    try:
        cmd = parse(sentence, linker)
    except ParseError:
        manipulator = words[0] if words and words[0] not in KEYWORDS else None
        at = next((i for i, w in enumerate(words[1:], 1) if w in ACTIONS), None)
        if at is None:
            return Fields(manipulator, None, None, words, parsed=False)
        action = ACTIONS[words[at]][0]
        rest = words[at + 1:]
        if words[at] == "pour":
            obj = rest[rest.index("from") + 1] if "from" in rest[:-1] else None
        else:
            obj = rest[0] if rest and rest[0] not in KEYWORDS else None
        return Fields(manipulator, action, obj, words, parsed=False)
    agent = cmd.roles.get(RS.hasAgent)
    action = cmd.action.term
    target = cmd.roles.get(RS.hasSource if action == RS.Pouring else RS.hasPatient)
    return Fields(agent.token if agent else None, action, target.token if target else None, words)


@dataclass(frozen=True)
class Judgement:
    """One captioned clip against its label; a field that does not apply to the clip is None."""

    video: str
    start_frame: int
    end_frame: int
    end_seconds: float
    label: str
    prediction: str
    confidence: float | None
    kind_label: str | None
    kind_predicted: str | None
    arm: bool | None  # None: the label names no specific arm
    action: bool
    object_label: str | None
    object_predicted: str | None
    object_exact: bool | None  # None (and the next three): the label names no object
    object_coarse: bool | None
    object_sets: tuple[frozenset, frozenset] | None
    sentence: bool
    parsed: bool

    @property
    def kind(self) -> bool:
        return self.kind_predicted is not None and self.kind_predicted == self.kind_label


def judge(label: str, prediction: str, taxonomy: Taxonomy, confidence: float | None = None,
          video: str = "", start_frame: int = 0, end_frame: int = 0, end_seconds: float = 0.0) -> Judgement:
    """Judge one predicted sentence against its label sentence (see the module docstring)."""
    truth = read_fields(label, taxonomy.linker)
    said = read_fields(prediction, taxonomy.linker)
    kind_label, kind_said = taxonomy.kind(truth.manipulator), taxonomy.kind(said.manipulator)
    arm = None
    if taxonomy.names_arm(truth.manipulator):
        arm = kind_said == ROBOT and taxonomy.same_or_below(said.manipulator, truth.manipulator)
    exact = coarse = sets = None
    if truth.object is not None:
        t_term, p_term = taxonomy.term(truth.object), taxonomy.term(said.object)
        exact = (t_term == p_term) if t_term is not None and p_term is not None else truth.object == said.object
        t_coarse, p_coarse = taxonomy.coarse(truth.object), taxonomy.coarse(said.object)
        coarse = (t_coarse == p_coarse) if t_coarse is not None else exact
        sets = (taxonomy.classes(truth.object), taxonomy.classes(said.object))
    if truth.manipulator is None:  # `none`: nothing acts, the sentence must be the same
        sentence = truth.words == said.words
    else:
        sentence = kind_label is not None and kind_label == kind_said and truth.words[1:] == said.words[1:]
    return Judgement(video, start_frame, end_frame, end_seconds, " ".join(truth.words), " ".join(said.words),
                     confidence, kind_label, kind_said, arm, truth.action is not None and truth.action == said.action,
                     truth.object, said.object, exact, coarse, sets, sentence, said.parsed)


# --- a model's clips ------------------------------------------------------------------------------

class CaptionedClip(Protocol):
    """What the scorer reads of a captioned clip (the captioner's records have these attributes)."""

    video: str  # the video's path, as given to the captioner
    start_frame: int
    end_frame: int
    end_seconds: float  # stream time of the clip's last frame
    text: str  # the final caption, as `rsk caption` reports it
    confidence: float


class ModelRun(Protocol):
    name: str
    checkpoint: str
    clips: Sequence[CaptionedClip]


@dataclass
class Row:
    """One model's (or the constant caption's) scores over the clips it captioned."""

    name: str
    checkpoint: str | None
    judgements: list[Judgement]
    dropped: int = 0  # clips past the last segment or between segments
    bleu4: float = NAN
    meteor: float = NAN
    bins: int = ECE_BINS
    constant: bool = False
    vocabulary: frozenset[str] | None = None  # the model's words, when the run says them

    @property
    def arm_clips_in_vocabulary(self) -> int | None:
        """Named-arm clips whose arm word the model can say at all (None: vocabulary unknown)."""
        if self.vocabulary is None:
            return None
        return sum(1 for j in self.judgements if j.arm is not None and j.label.split()[0] in self.vocabulary)

    @property
    def clips(self) -> int:
        return len(self.judgements)

    @property
    def kind(self) -> float:
        """Balanced over human and robot, on the clips whose label has a manipulator (not `none`)."""
        scored = [j for j in self.judgements if j.kind_label is not None]
        return balanced_accuracy([j.kind_label for j in scored], [j.kind_predicted for j in scored])

    def kind_recall(self, kind: str) -> float:
        return accuracy([j.kind for j in self.judgements if j.kind_label == kind])

    def count(self, kind: str) -> int:
        return sum(1 for j in self.judgements if j.kind_label == kind)

    @property
    def arm(self) -> float:
        return accuracy([j.arm for j in self.judgements if j.arm is not None])

    @property
    def arm_clips(self) -> int:
        return sum(1 for j in self.judgements if j.arm is not None)

    @property
    def action(self) -> float:
        return accuracy([j.action for j in self.judgements])

    @property
    def object_clips(self) -> int:
        return sum(1 for j in self.judgements if j.object_exact is not None)

    @property
    def object_exact(self) -> float:
        return accuracy([j.object_exact for j in self.judgements if j.object_exact is not None])

    @property
    def object_coarse(self) -> float:
        return accuracy([j.object_coarse for j in self.judgements if j.object_coarse is not None])

    @property
    def object_hierarchical(self) -> tuple[float, float, float]:
        return hierarchical_prf([j.object_sets for j in self.judgements if j.object_sets is not None])

    @property
    def sentence(self) -> float:
        return accuracy([j.sentence for j in self.judgements])

    def _confident(self) -> tuple[list[float], list[bool]]:
        if self.constant:
            return [], []
        pairs = [(j.confidence, j.sentence) for j in self.judgements if j.confidence is not None]
        return [c for c, _ in pairs], [r for _, r in pairs]

    @property
    def ece(self) -> float:
        conf, right = self._confident()
        return expected_calibration_error(conf, right, self.bins)

    @property
    def auroc(self) -> float:
        conf, right = self._confident()
        return auroc(conf, right)

    def calibration(self) -> list[tuple[int, float, float]]:
        conf, right = self._confident()
        return calibration_bins(conf, right, self.bins) if conf else []

    @property
    def mean_confidence(self) -> float:
        conf, _ = self._confident()
        return sum(conf) / len(conf) if conf else NAN

    def summary(self) -> dict[str, float | int | str | None]:
        """Every figure of the row as one dict (for scripts and tests)."""
        hp, hr, hf = self.object_hierarchical
        return {"name": self.name, "checkpoint": self.checkpoint, "clips": self.clips, "dropped": self.dropped,
                "kind_balanced": self.kind, "human_clips": self.count(HUMAN), "robot_clips": self.count(ROBOT),
                "human_recall": self.kind_recall(HUMAN), "robot_recall": self.kind_recall(ROBOT),
                "arm": self.arm, "arm_clips": self.arm_clips, "action": self.action,
                "object_clips": self.object_clips, "object_exact": self.object_exact, "object_hp": hp,
                "object_hr": hr, "object_hf": hf, "object_coarse": self.object_coarse, "sentence": self.sentence,
                "bleu4": self.bleu4, "meteor": self.meteor, "ece": self.ece, "ece_bins": self.bins,
                "auroc": self.auroc, "mean_confidence": self.mean_confidence}


@dataclass
class RealReport:
    """The rows of a real-clip evaluation (models first, then the constant caption) and its inputs."""

    labels: str
    videos: list[LabelledVideo]
    rows: list[Row] = field(default_factory=list)
    baseline: str = BASELINE
    tail: bool = True
    shared_object_classes: frozenset = frozenset()  # classes every labelled object lies under
    coarse_groups: tuple = ()  # the taxonomy's (name, classes) groups the coarse column used
    # row name -> rsk.kb.evaluation.steps.NextSteps, for the rows of smoothed steps (`rsk evaluate --steps`)
    next_steps: dict = field(default_factory=dict)

    @property
    def models(self) -> list[Row]:
        return [r for r in self.rows if not r.constant]


MAX_BINS = 1000


def check_settings(baseline: str | None, bins: int, linker: Linker | None = None) -> None:
    """UsageError for a constant caption the grammar rejects or a number of confidence bins outside
    1-1000 (called before any captioning, so a typo costs nothing: a billion bins, found only when
    scoring, ran out of memory after every video had been captioned)."""
    if bins < 1:
        raise UsageError(f"--bins {bins}: must be at least 1")
    if bins > MAX_BINS:
        raise UsageError(f"--bins {bins}: must be at most {MAX_BINS:,} (equal-width bins of a confidence in [0, 1])")
    if baseline is not None:
        try:
            parse(baseline, linker)
        except ParseError as exc:
            raise UsageError(f"--baseline {baseline!r}: {exc}") from None


TextScores = Callable[[Mapping[str, Sequence[str]], Mapping[str, str]], Mapping[str, float]]


def score_runs(videos: Sequence[LabelledVideo], runs: Iterable[ModelRun], taxonomy: Taxonomy | None = None,
               baseline: str | None = BASELINE, text_scores: TextScores | None = None, bins: int = ECE_BINS,
               labels: str = "", tail: bool = True) -> RealReport:
    """Judge every clip of every run against the labelled segment holding its last frame, and score.

    `baseline` (a sentence, or None for none) is scored on the same clips as a constant caption, one
    row for each different set of clips (models with one window length share one). `text_scores`
    gives corpus BLEU-4 and METEOR from references and hypotheses keyed alike (the CLI passes the
    coco-caption scorers); without it they are NaN.
    """
    taxonomy = taxonomy or Taxonomy.default()
    check_settings(baseline, bins, taxonomy.linker)
    by_path = {str(v.path): v for v in videos}
    report = RealReport(labels, list(videos), baseline=baseline or "", tail=tail, coarse_groups=taxonomy.coarse_groups)
    clip_sets: list[tuple[tuple, str, int]] = []  # (clips, first run with them, its dropped count)
    for run in runs:
        judged, dropped, keys = [], 0, []
        for clip in run.clips:
            video = by_path.get(str(Path(clip.video).resolve()))
            if video is None:
                raise UsageError(f"{clip.video}: captioned but not in the labels file")
            seg = video.segment_at(clip.end_seconds)
            if seg is None:
                dropped += 1
                continue
            judged.append(judge(seg.command, clip.text, taxonomy, float(clip.confidence), video.clip,
                                clip.start_frame, clip.end_frame, clip.end_seconds))
            keys.append((video.clip, clip.start_frame, clip.end_frame, clip.end_seconds, seg.command))
        words = getattr(run, "vocabulary", None)
        row = Row(run.name, run.checkpoint, judged, dropped, bins=bins,
                  vocabulary=frozenset(words) if words is not None else None)
        _text_scores(row, text_scores)
        report.rows.append(row)
        if tuple(keys) not in (k for k, _, _ in clip_sets):
            clip_sets.append((tuple(keys), run.name, dropped))
    label_sets = {j.object_sets[0] for row in report.rows for j in row.judgements if j.object_sets is not None}
    if len(label_sets) > 1:
        report.shared_object_classes = frozenset.intersection(*label_sets)
    if baseline is not None:
        sentence = " ".join(baseline.lower().split())
        for keys, name, dropped in clip_sets:
            judged = [judge(label, sentence, taxonomy, None, clip, s, e, t) for clip, s, e, t, label in keys]
            title = f"constant `{sentence}`" + (f" (clips of {name})" if len(clip_sets) > 1 else "")
            row = Row(title, None, judged, dropped, bins=bins, constant=True)
            _text_scores(row, text_scores)
            report.rows.append(row)
    return report


def _text_scores(row: Row, text_scores: TextScores | None) -> None:
    if text_scores is None or not row.judgements:
        return
    refs = {str(i): [j.label] for i, j in enumerate(row.judgements)}
    hyps = {str(i): j.prediction or "<empty>" for i, j in enumerate(row.judgements)}
    scores = text_scores(refs, hyps)
    row.bleu4 = float(scores.get("BLEU-4", NAN))
    row.meteor = float(scores.get("METEOR", NAN))
