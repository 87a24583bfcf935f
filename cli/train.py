"""`rsk train`: train the captioner (or every variant of Table I) on an RS-RGBD-layout dataset.

    rsk train data/ --out build/model --preset shipped
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, write_output

TrainEmit = emit_choices("TrainEmit", "text", "json")


@command
def train(
    data: Path = typer.Argument(..., help="Dataset root in the RS-RGBD layout (e.g. made by `rsk synth`); its training videos are used."),
    out: Path = typer.Option(Path("build/model"), "--out", "-o", help="Folder for best.pt (the model to use) and last.pt (to resume)."),
    preset: str = typer.Option("shipped", "--preset", help="Bundled preset (paper, shipped, shipped-synth, tiny) or a .toml file; docs/training.md says what each holds."),
    variant: Optional[List[str]] = typer.Option(None, "--variant", help="Model variant (seq2seq-concat-att, seq2seq-concat, seq2seq-att, seq2seq, ednet); repeat for several, each in OUT/<variant>/."),
    all_variants: bool = typer.Option(False, "--all-variants", help="Train every variant, each in OUT/<variant>/."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Override the preset's most epochs."),
    lr: Optional[float] = typer.Option(None, "--lr", help="Override the preset's learning rate."),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="Override the preset's batch size."),
    hidden: Optional[int] = typer.Option(None, "--hidden", help="Override the preset's hidden size."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Override the preset's seed."),
    threads: Optional[int] = typer.Option(None, "--threads", help="Torch CPU threads (preset default 1)."),
    features: Optional[Path] = typer.Option(None, "--features", help="Folder of cached backbone features (default: under ~/.cache/rsk)."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/last.pt."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
    emit: TrainEmit = typer.Option(TrainEmit.text, "--emit", help="The summary on stdout: text, or json (per variant: checkpoints, epochs, losses)."),
) -> None:
    """Train the seq2seq captioner: features once per frame, model selection on held-out training videos."""
    from rsk.captioner.train import train_dataset

    overrides = {"epochs": epochs, "lr": lr, "batch_size": batch_size, "hidden": hidden, "seed": seed, "threads": threads}
    results = train_dataset(data, out, preset, variants=list(variant or []), all_variants=all_variants,
                            overrides={k: v for k, v in overrides.items() if v is not None},
                            features_dir=features, resume=resume, progress=not quiet)
    if emit.value == "json":
        import json

        summary = {name: {"best": str(r.best), "last": str(r.last), "best_epoch": r.best_epoch, "epochs_run": r.epochs_run,
                          "best_val_loss": r.best_val_loss, "train_clips": r.train_clips, "val_clips": r.val_clips,
                          "seconds": r.seconds} for name, r in results.items()}
        write_output(json.dumps(summary, indent=2) + "\n", None)
        return
    for name, r in results.items():
        typer.echo(f"{name}: {r.best} (epoch {r.best_epoch} of {r.epochs_run}, validation loss {r.best_val_loss:.4f}, "
                   f"{r.train_clips} training / {r.val_clips} validation clips, {r.seconds:.0f} s)")


train.__doc__ = (train.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
