"""`rsk caption SOURCE`: caption a video, camera, frame folder or bag clip by clip into the dynamic graph."""
import sys
from pathlib import Path

import typer

from rsk.cli.common import Runtime, command, emit_choices

CaptionEmit = emit_choices("CaptionEmit", "ttl", "trig", "nquads", "nt", "json-ld", "jsonl")


@command
def caption(
    source: str = typer.Argument(..., help="A video file (mp4, avi, GIF, ...), an image glob, a camera index, an RS-RGBD frame folder (<video>/<i>_rgb.png) or a ROS/RealSense bag."),
    checkpoint: Path | None = typer.Option(None, "--checkpoint", help="A checkpoint from `rsk train` (best.pt, or its ONNX form best.onnx.zip); the shipped one if absent."),
    emit: CaptionEmit | None = typer.Option(None, "--emit", help="ttl, trig, nquads, nt, json-ld or jsonl (one JSON object per clip); from --out's suffix, else ttl."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Write the graph to FILE (atomically; nquads/jsonl clip by clip) instead of stdout."),
    store: str | None = typer.Option(None, "--store", help="Write into a store directory or SPARQL endpoint URL, one transaction per clip."),
    attention_video: Path | None = typer.Option(None, "--attention-video", help="Write OUT.mp4: each frame with its attention map and caption."),
    validate: bool = typer.Option(False, "--validate", help="Check each clip with the streaming SHACL shapes; violations on stderr, exit 1 if any."),
    expect: bool = typer.Option(True, "--expect/--no-expect", help="After each clip, the next step expected from the clips so far: rs:expectedNext in the graph, expected_next in --emit jsonl (docs/episodes.md)."),
    realtime: bool = typer.Option(False, "--realtime", help="Keep up with the source's frame rate: a camera drops frames when behind, a file is read at its rate."),
    base: str | None = typer.Option(None, "--base", help="Base IRI of the run's clips and entities (default urn:rsk:run:<utc>-<hex>/)."),
    window: int | None = typer.Option(None, "--window", help="Frames per clip, L (default: the checkpoint's second, 30 frames at 30 fps, 15 at 15 fps); a clip every floor(L/2) frames."),
    tail: bool = typer.Option(False, "--tail", help="Also caption the frames after the last full clip (and videos shorter than one window)."),
    fps: float | None = typer.Option(None, "--fps", help="The source's frames per second, for image folders (30 assumed) or a wrong rate in a file: clip times and lengths follow it."),
    topic: str | None = typer.Option(None, "--topic", help="Image topic of a ROS bag (the only one if absent)."),
    backbone_weights: Path | None = typer.Option(None, "--backbone-weights", help="Weights file for a resnet50 checkpoint (torchvision format)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar with frames/s on stderr (when it is a terminal)."),
    runtime: Runtime = typer.Option(Runtime.onnx, "--runtime", help="onnx: backbone and captioner on onnxruntime, no torch needed (a .pt is exported once, cached); torch: both in PyTorch, the reference."),
    perception: bool = typer.Option(True, "--perception/--no-perception", help="Name what the model finds unfamiliar (real cameras) from the ImageNet head, a hand detector and motion, through the ontology."),
    min_confidence: float | None = typer.Option(None, "--min-confidence", help="Leave out clips whose confidence is below P (0-1); the summary counts them."),
    agents: str | None = typer.Option(None, "--agents", help="The agents that work where the camera is, comma-separated (e.g. human,wam): the expected next step follows what training showed with those agents present."),
    transitions: Path | None = typer.Option(None, "--transitions", help="A transition table of your own tasks (tools/learn_transitions.py -o FILE) for the expected next step and perception's action filter, instead of the bundled one (docs/episodes.md)."),
) -> None:
    """Caption a video stream into the time-stamped dynamic knowledge graph, clip by clip; Ctrl-C stops cleanly, every clip so far in the output (exit 130)."""
    from rsk.cli.wiring import caption_clips, record_run
    clips = lambda: caption_clips(source, checkpoint, perception=perception, window=window, tail=tail, fps=fps, realtime=realtime, topic=topic, backbone_weights=backbone_weights, runtime=runtime.value, attention_video=attention_video, transitions=transitions, progress=sys.stderr if progress and sys.stderr.isatty() else None)  # noqa: E731 - opened once the outputs are checked
    run = record_run(clips, emit=emit.value if emit else None, out=out, store=store, validate=validate, expect=expect, base=base, sink=sys.stdout, on_result=lambda r: typer.echo(r.line(), err=True), min_confidence=min_confidence, on_notice=lambda line: typer.echo(line, err=True), agents=agents, transitions=transitions, on_summary=lambda line: typer.echo(line, err=True))
    raise typer.Exit(130 if run.interrupted else 1 if run.violations else 0)
