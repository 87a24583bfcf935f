"""`rsk evaluate`: score checkpoints on a dataset's evaluation splits (BLEU, METEOR, ROUGE-L, CIDEr, pointing game),
or on real clips with hand labels (`--real`: manipulator kind and arm, action, object through the ontology,
sentence, calibration), beside a constant caption.

    rsk evaluate data/ --checkpoint build/model/best.pt
    rsk evaluate data/ --all-variants build/models --markdown docs/results.md
    rsk evaluate --real labels.jsonl --checkpoint old.pt --checkpoint new.pt --markdown docs/real-video.md
"""
from __future__ import annotations

import inspect
import sys
from contextlib import nullcontext
from pathlib import Path
from typing import List, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, Runtime, check_writable, command, emit_choices, write_output
from rsk.errors import UsageError

EvaluateEmit = emit_choices("EvaluateEmit", "md", "json")


@command
def evaluate(
    data: Optional[Path] = typer.Argument(None, help="Dataset root in the RS-RGBD layout; its evaluation videos are scored (not with --real)."),
    checkpoint: Optional[List[Path]] = typer.Option(None, "--checkpoint", "-c", help="A checkpoint (repeatable); default: the shipped one."),
    all_variants: Optional[Path] = typer.Option(None, "--all-variants", help="Score DIR/<variant>/best.pt of every variant `rsk train --all-variants` wrote."),
    split: Optional[List[str]] = typer.Option(None, "--split", help="Only these splits (stream, unknown, complex); repeatable."),
    beam: int = typer.Option(1, "--beam", help="Beam size; 1 = greedy decoding."),
    meteor: bool = typer.Option(True, "--meteor/--no-meteor", help="METEOR needs Java; --no-meteor leaves it out."),
    features: Optional[Path] = typer.Option(None, "--features", help="Folder of cached backbone features (default: under ~/.cache/rsk)."),
    markdown: Optional[Path] = typer.Option(None, "--markdown", help="Write the results page (table, setup, command) to FILE."),
    predictions: Optional[Path] = typer.Option(None, "--predictions", help="Write every clip's reference and prediction as JSON lines."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
    real: Optional[Path] = typer.Option(None, "--real", help="Score real clips instead: a labels file (JSON lines: clip path relative to it, segments with from_s, to_s, command; optional fps, the rate the segments were timed at)."),
    tail: bool = typer.Option(True, "--tail/--no-tail", help="With --real: also caption each video's last frames, as `rsk caption --tail` does."),
    baseline: str = typer.Option("robot move centric_mug", "--baseline", help="With --real: the constant caption scored beside the models ('' for none)."),
    bins: int = typer.Option(10, "--bins", help="With --real: equal-width confidence bins of the expected calibration error."),
    steps: bool = typer.Option(False, "--steps", help="With --real: beside each model, a row judging every clip by the step that holds it, as `rsk episodes` smooths the video's clips with the task grammar."),
    contact_sheet: Optional[Path] = typer.Option(None, "--contact-sheet", help="With --real: write a PNG of a few frames per video with label and captions (keep it out of the repository when the clips' licences forbid copies)."),
    emit: EvaluateEmit = typer.Option(EvaluateEmit.md, "--emit", help="md (the markdown table) or json (every split's scores; not with --real)."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write the table (or JSON) to FILE instead of stdout."),
    runtime: Runtime = typer.Option(Runtime.onnx, "--runtime", help="onnx: the captioner on onnxruntime, no torch needed (a .pt is exported once, cached); torch: in PyTorch."),
) -> None:
    """Score captions against the ground truth per split, and the attention pointing game against the boxes.

    With --real LABELS.jsonl: caption every clip of the labelled videos as
    `rsk caption --tail` does and judge it against the segment holding its
    last frame: manipulator kind (balanced accuracy) and named arm, action,
    acted-on object (exact, hierarchical P/R/F1, coarse group through the
    ontology), whole sentence, BLEU-4 / METEOR, and the ECE and AUROC of the
    confidence. One row per --checkpoint, one for the constant --baseline;
    with --steps, one more per checkpoint judging each clip by its smoothed
    step (`rsk episodes`), and how often the step expected next was the
    labelled one. --markdown writes the page (docs/real-video.md), keeping
    its block of hand-written failure modes.
    """
    check_writable(markdown, "--markdown")
    check_writable(predictions, "--predictions")
    if real is not None:
        if data is not None or split or features is not None:
            raise UsageError("--real scores a labels file: leave out DATA, --split and --features")
        if emit.value == "json":
            raise UsageError("--emit json writes dataset scores; with --real use --markdown or --predictions")
        return _evaluate_real(real, list(checkpoint or []), all_variants, beam, meteor, markdown, predictions,
                              contact_sheet, baseline, tail, bins, quiet, out, steps)
    if steps:
        raise UsageError("--steps judges real clips by their smoothed steps: give --real LABELS.jsonl")
    if data is None:
        raise UsageError("give a dataset folder DATA, or --real LABELS.jsonl")
    from rsk.captioner.evaluate import evaluate_dataset, markdown_table, results_page, predictions_jsonl

    reports = evaluate_dataset(data, checkpoints=list(checkpoint or []), variants_dir=all_variants,
                               splits=list(split or []), beam_size=beam, meteor=meteor, features_dir=features,
                               progress=not quiet, runtime=runtime.value)
    if emit.value == "json":
        import dataclasses
        import json

        rows = [{"variant": r.variant, "checkpoint": r.checkpoint,
                 "splits": {name: dataclasses.asdict(sc) for name, sc in r.splits.items()}} for r in reports]
        write_output(json.dumps(rows, indent=2) + "\n", out)
    else:
        write_output(markdown_table(reports), out)
    if markdown is not None:
        write_output(results_page(reports, data, beam, command=" ".join(["rsk", *sys.argv[1:]])), markdown)
    if predictions is not None:
        write_output(predictions_jsonl(reports), predictions)


def _evaluate_real(labels: Path, checkpoints: List[Path], variants: Optional[Path], beam: int, meteor: bool,
                   markdown: Optional[Path], predictions: Optional[Path], sheet: Optional[Path], baseline: str,
                   tail: bool, bins: int, quiet: bool, out: Optional[Path] = None, steps: bool = False) -> None:
    from functools import partial

    from rsk.captioner.evaluate import MeteorJar, score_captions
    from rsk.captioner.videos import caption_checkpoints, checkpoint_paths, contact_sheet
    from rsk.kb.evaluation.judge import check_settings, read_labels, score_runs
    from rsk.kb.evaluation.page import predictions_jsonl, real_video_page, score_table, sheet_picks
    from rsk.kb.ontology.grounding import ground_clips, object_synsets

    check_settings(baseline.strip() or None, bins)
    previous = _previous_page(markdown)  # before the captioning: a page that cannot be read costs nothing
    videos = read_labels(labels)
    with MeteorJar() if meteor else nullcontext() as jar:  # first: no Java fails before the captioning
        runs = caption_checkpoints([v.path for v in videos], checkpoint_paths(checkpoints, variants), tail=tail,
                                   beam_size=beam, progress=not quiet, perception=object_synsets(),
                                   name_clips=ground_clips, rates=[v.rate for v in videos])
        if steps:
            from rsk.kb.evaluation.steps import smoothed_run

            runs = [r for run in runs for r in (run, smoothed_run(run))]
        report = score_runs(videos, runs, baseline=baseline.strip() or None, bins=bins, labels=str(labels), tail=tail,
                            text_scores=partial(score_captions, meteor=jar or False))
        if steps:
            from rsk.kb.evaluation.steps import StepRun, score_next_steps

            report.next_steps = {r.name: score_next_steps(videos, r) for r in runs if isinstance(r, StepRun)}
    write_output(score_table(report), out)
    if sheet is not None:
        write_output(contact_sheet(sheet_picks(report)), sheet)
    if markdown is not None:
        write_output(real_video_page(report, " ".join(["rsk", *sys.argv[1:]]), previous,
                                     str(sheet) if sheet else None), markdown)
    if predictions is not None:
        write_output(predictions_jsonl(report), predictions)


def _previous_page(markdown: Optional[Path]) -> Optional[str]:
    """The page --markdown replaces (its hand-written block is kept), read before any work."""
    if markdown is None or not markdown.is_file():
        return None
    try:
        return markdown.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--markdown {markdown}: cannot read the page it would replace ({exc}); "
                         "give another file") from None


evaluate.__doc__ = inspect.cleandoc(evaluate.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
