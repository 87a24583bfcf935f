"""`rsk evaluate`: score checkpoints on a dataset's evaluation splits (BLEU, METEOR, ROUGE-L, CIDEr, pointing game).

    rsk evaluate data/ --checkpoint build/model/best.pt
    rsk evaluate data/ --all-variants build/models --markdown docs/results.md
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, Runtime, command, write_output


@command
def evaluate(
    data: Path = typer.Argument(..., help="Dataset root in the RS-RGBD layout; its evaluation videos are scored."),
    checkpoint: Optional[List[Path]] = typer.Option(None, "--checkpoint", "-c", help="A checkpoint (repeatable); default: the shipped one."),
    all_variants: Optional[Path] = typer.Option(None, "--all-variants", help="Score DIR/<variant>/best.pt of every variant `rsk train --all-variants` wrote."),
    split: Optional[List[str]] = typer.Option(None, "--split", help="Only these splits (stream, unknown, complex); repeatable."),
    beam: int = typer.Option(1, "--beam", help="Beam size; 1 = greedy decoding."),
    meteor: bool = typer.Option(True, "--meteor/--no-meteor", help="METEOR needs Java; --no-meteor leaves it out."),
    features: Optional[Path] = typer.Option(None, "--features", help="Folder of cached backbone features (default: under ~/.cache/rsk)."),
    markdown: Optional[Path] = typer.Option(None, "--markdown", help="Write the results page (table, setup, command) to FILE."),
    predictions: Optional[Path] = typer.Option(None, "--predictions", help="Write every clip's reference and prediction as JSON lines."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
    runtime: Runtime = typer.Option(Runtime.onnx, "--runtime", help="onnx: the captioner on onnxruntime, no torch needed (a .pt is exported once, cached); torch: in PyTorch."),
) -> None:
    """Score captions against the ground truth per split, and the attention pointing game against the boxes.

    """
    from rsk.captioner.evaluate import evaluate_dataset, markdown_table, results_page, predictions_jsonl

    reports = evaluate_dataset(data, checkpoints=list(checkpoint or []), variants_dir=all_variants,
                               splits=list(split or []), beam_size=beam, meteor=meteor, features_dir=features,
                               progress=not quiet, runtime=runtime.value)
    typer.echo(markdown_table(reports), nl=False)
    if markdown is not None:
        write_output(results_page(reports, data, beam, command=" ".join(["rsk", *sys.argv[1:]])), markdown)
    if predictions is not None:
        write_output(predictions_jsonl(reports), predictions)


evaluate.__doc__ = (evaluate.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
