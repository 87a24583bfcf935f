"""`rsk features DATASET --out DIR`: backbone features of a dataset for training, in parallel, resumable.

    rsk features data/ --out build/features --preset shipped --workers 4
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import List, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, write_output

FeaturesEmit = emit_choices("FeaturesEmit", "text", "json")


@command
def features(
    data: Path = typer.Argument(..., help="Dataset root in the RS-RGBD layout (frame folders or videos, with semantics/)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Feature folder (shards + index.json); default: the one `rsk train DATA` reads, under ~/.cache/rsk."),
    preset: str = typer.Option("shipped", "--preset", help="Take the backbone and frame step of this training preset (what `rsk train --preset` will read)."),
    backbone: Optional[str] = typer.Option(None, "--backbone", help="Override the preset's backbone (efficientnet-lite0, -s16, -s8)."),
    frame_step: Optional[int] = typer.Option(None, "--frame-step", help="Store every k-th frame (the preset's frame_stride if absent)."),
    workers: int = typer.Option(min(8, os.cpu_count() or 1), "--workers", "-j", help="Worker processes, each decoding videos and running the backbone on its share of the cores."),
    device: str = typer.Option("auto", "--device", help="auto (a GPU when torch sees one), cpu (onnxruntime), or cuda (PyTorch, batches of 64)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Frames per backbone call (16 on the CPU, 64 on a GPU)."),
    split: Optional[List[str]] = typer.Option(None, "--split", help="Only videos of these splits (train, stream, unknown, complex); repeatable."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    emit: FeaturesEmit = typer.Option(FeaturesEmit.text, "--emit", help="The summary on stdout: text, or json (videos computed and already there, frames, frames/s)."),
) -> None:
    """Compute backbone features of every annotated video once, into fp16 memory-mapped shards.

    A stopped run (Ctrl-C, kill, crash) keeps every finished video: run the same command again and
    it computes only the rest. `rsk train DATA --features DIR` and `rsk evaluate DATA --features DIR`
    read the folder.
    """
    from tqdm import tqdm

    from rsk.captioner.config import load_preset
    from rsk.captioner.extraction import extract_dataset
    from rsk.captioner.features import default_features_dir

    _, train_cfg = load_preset(preset)
    name = backbone or train_cfg.backbone
    step = frame_step if frame_step is not None else train_cfg.frame_stride
    out = out if out is not None else default_features_dir(data, name, step)
    bar = tqdm(unit="frame", desc="features", disable=quiet, leave=False, mininterval=0.5)

    def tick(run) -> None:
        bar.total = run.frames_total
        bar.update(run.frames - bar.n)
        bar.set_postfix_str(f"videos {run.computed + run.skipped}/{run.videos}", refresh=False)

    try:
        run = extract_dataset(data, out, name, step, workers, device, batch, splits=list(split or []), on_progress=tick)
    finally:
        bar.close()
    if emit.value == "json":
        import json

        write_output(json.dumps({"folder": str(run.root), "videos": run.videos, "computed": run.computed,
                                 "already_there": run.skipped, "frames": run.frames, "seconds": round(run.seconds, 3),
                                 "frames_per_second": round(run.frames_per_second, 1), "workers": run.workers,
                                 "device": run.device, "interrupted": run.interrupted}, indent=2) + "\n", None)
    else:
        typer.echo(run.summary())
    if run.interrupted:
        raise typer.Exit(130)


features.__doc__ = (features.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
