"""The real-clip evaluation as text: the score table, the results page, JSON lines, contact-sheet picks.

    text = real_video_page(report, command="rsk evaluate --real labels.jsonl", previous=old_page)

The page keeps one hand-written block when it is regenerated: the failure modes, between the
FAILURE_BEGIN and FAILURE_END marks, with generated numbers before and after it.
"""
from __future__ import annotations

import json
import math
import re
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path

from rsk.kb.evaluation.judge import HUMAN, ROBOT, Judgement, RealReport, Row

FAILURE_BEGIN = "<!-- failure-modes: begin (hand-written; `rsk evaluate --real ... --markdown` keeps this block) -->"
FAILURE_END = "<!-- failure-modes: end -->"
FAILURE_PLACEHOLDER = ("*The failure modes in words go here (written by hand, not generated). The numbers above "
                       "and below this block are regenerated with the page; this block is kept.*")
_BLOCK = re.compile(re.escape(FAILURE_BEGIN) + r"\n(.*?)\n?" + re.escape(FAILURE_END), re.S)


def fmt(value: float | None, digits: int = 2) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _shown(path: str | None) -> str:
    """A path relative to the working folder when it lies inside it (pages do not name a home folder)."""
    if not path:
        return "–"
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path


def _local(term) -> str:
    text = str(term)
    return text.rsplit("#", 1)[-1] if "#" in text else text


def _mark(value: bool | None) -> str:
    return "–" if value is None else ("✓" if value else "✗")


def score_table(report: RealReport) -> str:
    """One row per model and per constant caption, two decimals (what `rsk evaluate --real` prints)."""
    bins = report.rows[0].bins if report.rows else 10
    head = ("| Model | Clips | Kind (balanced) | Human / robot recall | Named arm | Action | Object exact "
            "| Object hP / hR / hF | Object coarse | Sentence | BLEU-4 | METEOR "
            f"| ECE ({bins} bins) | AUROC |")
    lines = [head, "|" + "---|" + "---:|" * 13]
    for r in report.rows:
        hp, hr, hf = r.object_hierarchical
        lines.append(
            f"| {r.name} | {r.clips} | {fmt(r.kind)} | {fmt(r.kind_recall(HUMAN))} / {fmt(r.kind_recall(ROBOT))} "
            f"| {fmt(r.arm)} | {fmt(r.action)} | {fmt(r.object_exact)} | {fmt(hp)} / {fmt(hr)} / {fmt(hf)} "
            f"| {fmt(r.object_coarse)} | {fmt(r.sentence)} | {fmt(r.bleu4)} | {fmt(r.meteor)} | {fmt(r.ece)} "
            f"| {fmt(r.auroc)} |")
    return "\n".join(lines) + "\n"


def predictions_jsonl(report: RealReport) -> str:
    """Every judged clip of every row as one JSON object per line."""
    out = []
    for row in report.rows:
        for j in row.judgements:
            out.append(json.dumps({
                "model": row.name, "video": j.video, "start_frame": j.start_frame, "end_frame": j.end_frame,
                "end_seconds": round(j.end_seconds, 3), "label": j.label, "prediction": j.prediction,
                "confidence": None if j.confidence is None else round(j.confidence, 4),
                "kind_label": j.kind_label, "kind_predicted": j.kind_predicted, "kind": j.kind, "arm": j.arm,
                "action": j.action, "object_label": j.object_label, "object_predicted": j.object_predicted,
                "object_exact": j.object_exact, "object_coarse": j.object_coarse, "sentence": j.sentence,
                "parsed": j.parsed}))
    return "".join(line + "\n" for line in out)


def kept_block(previous: str | None) -> str:
    """The hand-written failure-modes text of an earlier page, or the placeholder."""
    if previous:
        match = _BLOCK.search(previous)
        if match and match.group(1).strip():
            return match.group(1).rstrip("\n")
    return FAILURE_PLACEHOLDER


def sheet_picks(report: RealReport, per_video: int = 4) -> list[tuple[Path, list[tuple[int, list[str]]]]]:
    """For a contact sheet: `per_video` clips spread over each video, the last frame of each, with
    its time, label and every row's prediction (models only)."""
    models = report.models
    if not models:
        return []
    by_video: dict[str, list[int]] = defaultdict(list)
    first = models[0].judgements
    for i, j in enumerate(first):
        by_video[j.video].append(i)
    out = []
    for video in report.videos:
        idx = by_video.get(video.clip, [])
        if not idx:
            continue
        chosen = sorted({idx[round(k * (len(idx) - 1) / max(1, per_video - 1))] for k in range(min(per_video, len(idx)))})
        picks = []
        for i in chosen:
            j = first[i]
            lines = [f"{Path(video.clip).name} {j.end_seconds:.1f}s", f"label: {j.label}"]
            for row in models:
                match = next((m for m in row.judgements if m.video == j.video and m.end_frame == j.end_frame), None)
                if match is not None:
                    lines.append(f"{'ok' if match.sentence else 'x'} {fmt(match.confidence)} {match.prediction}")
            picks.append((j.end_frame, lines))
        out.append((video.path, picks))
    return out


def _confusion(row: Row) -> list[str]:
    pairs = Counter((j.label.split()[1] if len(j.label.split()) > 1 else j.label,
                     _action_said(j)) for j in row.judgements)
    truth = sorted({t for t, _ in pairs})
    said = sorted({s for _, s in pairs})
    lines = ["| label \\ said | " + " | ".join(said) + " |", "|---|" + "---:|" * len(said)]
    for t in truth:
        lines.append(f"| {t} | " + " | ".join(str(pairs.get((t, s), 0) or "·") for s in said) + " |")
    return lines


def _action_said(j: Judgement) -> str:
    from rsk.kb.ontology.command import ACTIONS

    words = j.prediction.split()
    return next((w for w in words[1:] if w in ACTIONS), "(none)")


def _per_video(report: RealReport) -> list[str]:
    models = report.models
    head = "| Video | Labelled manipulator | Clips | " + " | ".join(
        f"{r.name}: kind / action / sentence" for r in models) + " |"
    lines = [head, "|---|---|---:|" + "---:|" * len(models)]
    for video in report.videos:
        cells = []
        n = 0
        for row in models:
            js = [j for j in row.judgements if j.video == video.clip]
            n = max(n, len(js))
            if not js:
                cells.append("–")
                continue
            share = lambda xs: sum(xs) / len(xs)  # noqa: E731
            cells.append(f"{fmt(share([j.kind for j in js]))} / {fmt(share([j.action for j in js]))} / "
                         f"{fmt(share([j.sentence for j in js]))}")
        lines.append(f"| {video.clip} | {video.manipulator or '–'} | {n} | " + " | ".join(cells) + " |")
    return lines


def real_video_page(report: RealReport, command: str = "", previous: str | None = None,
                    sheet: str | None = None) -> str:
    """docs/real-video.md: what was scored and how, the table, calibration, the failure-modes block
    (kept from `previous`), per-video and per-clip predictions."""
    rows = report.rows
    models = report.models
    total = rows[0].clips if rows else 0
    dropped = rows[0].dropped if rows else 0
    first = rows[0] if rows else None
    humans = first.count(HUMAN) if first else 0
    bins = first.bins if first else 10
    lines = [
        "# Real video: the captioner on real camera clips",
        "",
        "Generated by `rsk evaluate --real` (the command is at the end); do not edit by hand, except the",
        "failure-modes block, which the command keeps when it rewrites the page.",
        "",
        f"Labels: `{report.labels}`, {len(report.videos)} videos. Each video is captioned clip by clip exactly as",
        f"`rsk caption VIDEO{' --tail' if report.tail else ''}` captions it (a window of L frames, the checkpoint's clip",
        "length at its training rate: 30 frames at 30 fps, 15 at 15 fps; a clip every floor(L/2) frames" +
        (", and a tail clip of the last L frames when frames arrived after the last full clip" if report.tail else "") + ");",
        "each clip's caption text and confidence are what that command stores. A video is read at its file's rate,",
        "or at the labels' `fps` where that differs by more than 1 % (as `rsk caption --fps` would read it).",
        "A clip is labelled, as the paper",
        "labels clips, by the segment holding its last frame; clips whose last frame lies past the last segment",
        f"or between segments are dropped. Scored: **{total} clips** ({humans} of a human, {total - humans} of a robot;",
        f"{dropped} dropped).",
        "",
        "How each field is judged (`rsk.kb.evaluation.judge`):",
        "- *Kind*: human or robot, as balanced accuracy (the mean of the human and the robot recall, since most",
        "  clips show robots). A word the ontology puts under `rs:HumanHand` is human; under another",
        "  `rs:Manipulator` class, or a manipulator word the ontology lacks, a robot.",
        "- *Named arm*: on the clips whose label names a specific arm (not `robot_arm`): right only when the",
        "  prediction names that arm (or a subclass of it). A generic robot word is right as a kind, wrong here.",
        "- *Action*: the action's ontology class (`move` and `empty_move` differ).",
        "- *Object*: the acted-on object (the patient of grasp, hold, move and release, the source of a pour), on",
        "  the clips whose label names one (empty moves have none and are left out of the object columns). *Exact*:",
        "  the same class. *hP / hR / hF*: hierarchical precision, recall and F1 over each class and its named",
        "  superclasses (Kiritchenko et al. 2005), summed over the clips. *Coarse*: the same group of bottle, cup",
        "  or mug, kettle, pot or lid, bowl, each group a set of ontology classes reached through the taxonomy"
        + (" (" + "; ".join(f"{name}: " + " or ".join(f"`{_local(c)}`" for c in sorted(classes, key=str))
                            for name, classes in report.coarse_groups) + ")." if report.coarse_groups else "."),
        *(["  Every labelled object here lies under " + ", ".join(
            f"`{_local(c)}`" for c in sorted(report.shared_object_classes, key=str)) + ",",
           "  so any prediction of a class under them earns that much hierarchical credit."]
          if report.shared_object_classes else []),
        "- *Sentence*: the manipulator right as a kind and every later word equal to the label's: `robot move",
        "  centric_mug` is right for `ur_arm move centric_mug`.",
        "- *BLEU-4 / METEOR*: coco-caption corpus scores, the label command as the one reference.",
        f"- *ECE*: expected calibration error of the clip confidence against \"sentence right\", {bins} equal-width",
        "  bins; *AUROC*: the chance that a right clip has a higher confidence than a wrong one. A constant",
        "  caption has no confidence, so neither.",
        "",
        "## Scores",
        "",
        score_table(report).rstrip(),
        "",
    ]
    for r in models:
        said = r.arm_clips_in_vocabulary
        arms = f"named-arm clips {r.arm_clips}" + (f" (the model's vocabulary has the arm word of {said})" if said is not None else "")
        lines.append(f"- {r.name}: checkpoint `{_shown(r.checkpoint)}`, mean confidence {fmt(r.mean_confidence)}, "
                     f"{arms}, object clips {r.object_clips}.")
    if models:
        lines.append("")
    if report.next_steps:
        lines += ["What `rsk episodes` expects after each smoothed step, against the labelled segment after the one the",
                  "step overlaps most (steps overlapping only the last segment are not scored; the transition table is",
                  "the one learned from the synthetic training videos):", "",
                  "| Steps | Steps scored | Next step: kind and action right | Action right |", "|---|---:|---:|---:|"]
        for name, n in report.next_steps.items():
            share = (lambda k: f"{k} ({fmt(k / n.scored)})" if n.scored else str(k))  # noqa: E731
            lines.append(f"| {name} | {n.scored} | {share(n.right)} | {share(n.action_right)} |")
        lines.append("")
    lines += ["## Calibration", "", "Clips per confidence bin, with their mean confidence and the share whose sentence is right.", ""]
    for r in models:
        cells = [(k, b) for k, b in enumerate(r.calibration()) if b[0]]
        lines += [f"{r.name}:", "", "| Confidence bin | Clips | Mean confidence | Sentence right |", "|---|---:|---:|---:|"]
        for k, (count, conf, acc) in cells:
            lines.append(f"| {k / bins:.1f}–{(k + 1) / bins:.1f} | {count} | {fmt(conf)} | {fmt(acc)} |")
        lines.append("")
    lines += ["## Failure modes", "", FAILURE_BEGIN, kept_block(previous), FAILURE_END, ""]
    for r in models:
        lines += [f"Actions said against actions labelled, {r.name} (clips):", "", *_confusion(r), ""]
        wrong = sorted((j for j in r.judgements if not j.sentence and j.confidence is not None),
                       key=lambda j: -j.confidence)[:5]
        if wrong:
            lines += [f"The most confident wrong clips of {r.name}:", "", "| Video | t (s) | Label | Prediction | Confidence |",
                      "|---|---:|---|---|---:|"]
            lines += [f"| {j.video} | {j.end_seconds:.1f} | {j.label} | {j.prediction} | {fmt(j.confidence)} |" for j in wrong]
            lines.append("")
        said = Counter(j.prediction for j in r.judgements).most_common(5)
        lines += [f"Most frequent captions of {r.name}: " + "; ".join(f"`{s}` ({n})" for s, n in said) + ".", ""]
    lines += ["## Per video", "", *_per_video(report), "", "## Per clip", ""]
    for r in models:
        lines += [f"### {r.name}", "",
                  "| Video | Frames | t (s) | Label | Prediction | Confidence | Kind | Arm | Action | Object | Coarse | Sentence |",
                  "|---|---|---:|---|---|---:|---|---|---|---|---|---|"]
        for j in r.judgements:
            lines.append(f"| {j.video} | {j.start_frame}–{j.end_frame} | {j.end_seconds:.2f} | {j.label} | {j.prediction} "
                         f"| {fmt(j.confidence)} | {_mark(j.kind)} | {_mark(j.arm)} | {_mark(j.action)} "
                         f"| {_mark(j.object_exact)} | {_mark(j.object_coarse)} | {_mark(j.sentence)} |")
        lines.append("")
    lines += ["## Contact sheet", "",
              "A contact sheet (a few frames of every video with the label and each model's caption) is written only",
              "on request, with `--contact-sheet FILE`, outside the repository (e.g. `build/real-video.png`): the",
              "frames come from clips whose licences do not allow redistribution, so this page links to no image",
              "of them and nothing of the clips is committed."
              + (f" This run wrote it to `{sheet}`." if sheet else ""), "",
              "## Command", "", "```sh", command or "rsk evaluate --real LABELS.jsonl", "```", ""]
    return "\n".join(lines)

