"""`rsk synth`: generate synthetic manipulation videos in the RS-RGBD layout, with ground truth.

    rsk synth -o data --videos 200 --split all --workers 2
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, deprecated, emit_choices, renamed
from rsk.errors import UsageError

SynthEmit = emit_choices("SynthEmit", "png", "mp4")


@command
def synth(
    old_out: Optional[Path] = typer.Argument(None, hidden=True, metavar="", help="(old spelling of --out)"),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Dataset root to write (<root>/<task>/<video>/...)."),
    videos: int = typer.Option(40, "--videos", "-n", help="Videos to make; with --split all, a tenth per "
                               "evaluation split and the rest for training."),
    seed: int = typer.Option(0, "--seed", help="Dataset seed (0-9999); each split offsets it, so training "
                             "and evaluation never share a video seed."),
    split: str = typer.Option("train", "--split", help="train | stream | unknown | complex | all."),
    size: str = typer.Option("320x240", "--size", help="Frame size WxH."),
    emit: Optional[SynthEmit] = typer.Option(None, "--emit", help="png (RS-RGBD frame folders, the default) or mp4 (one file per video)."),
    workers: int = typer.Option(1, "--workers", "-j", help="Processes rendering in parallel."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace videos that already exist."),
    old_format: Optional[SynthEmit] = typer.Option(None, "--format", hidden=True),
) -> None:
    """Generate table-top manipulation videos with per-frame commands and boxes (docs/data.md)."""
    from tqdm import tqdm

    from rsk.captioner.synth import write_dataset

    if old_out is not None:
        if out is not None:
            raise UsageError("give the dataset root once, with -o/--out")
        deprecated("the dataset root as an argument (`rsk synth DIR`)", "`rsk synth -o DIR`")
        out = old_out
    if out is None:
        raise UsageError("give the dataset root to write with -o/--out")
    out_dir = out
    fmt = renamed(emit, old_format, "--emit", "--format", default=SynthEmit.png).value

    try:
        width, height = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size {size!r}: expected WxH, e.g. 320x240") from None
    done = 0
    with tqdm(unit="video", desc="rsk synth", leave=False) as bar:
        def tick(frames: int, total: int) -> None:
            nonlocal done
            done += 1
            bar.total = total
            bar.update(1)
            bar.set_postfix(frames=frames)

        try:
            report = write_dataset(out_dir, videos, seed, split.lower(), width, height, fmt.lower(), workers,
                                   overwrite, progress=tick)
        except KeyboardInterrupt:
            typer.echo(f"rsk: interrupted; {done} complete videos kept in {out_dir} (rerun with --overwrite "
                       "to redo them)", err=True)
            raise typer.Exit(130) from None
    typer.echo(f"{len(report.videos)} videos, {report.frames} frames in {report.seconds:.1f} s -> {out_dir}")


synth.__doc__ = (synth.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
