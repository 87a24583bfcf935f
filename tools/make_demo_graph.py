"""Write the example dynamic graphs of docs/queries.md by captioning videos with the shipped model.

    .venv/bin/python tools/make_demo_graph.py        # -> examples/demo_graph.trig, examples/demo_human.trig

`demo_graph.trig`: a WAM pouring cold milk from a milk can into a glass cup, then a drink from a
plastic bottle into a mug: two synthetic videos of the training distribution (`rsk synth`, train
split, seed 2, videos 1 and 5), rendered into one RS-RGBD frame folder and played one after the
other. They were picked as two the model captions without a mistake, so that the queries of the
docs read cleanly; docs/results.md has its scores on held-out videos, mistakes included (it took
the glass cup of seed 2's video 13 for a glass mug). `demo_human.trig`: `examples/pour.mp4`, a
human pouring cold water from a glass cup, as `rsk caption examples/pour.mp4` captions it.

Both are captioned by the shipped checkpoint through rsk's own pipeline
(`rsk.captioner.pipeline.caption_source` -> `rsk.kb.graph.recorder.record`) at the authors' clip
sampling (a 30-frame window, a clip every 15 frames): the captions, confidences and word
probabilities are the model's, and the graphs name it by its file's hash. Fixed base IRIs, sources
and run times keep the files stable from one regeneration to the next.
"""
from __future__ import annotations

import sys
import tempfile
from datetime import datetime, timedelta, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WAM_VIDEOS = (("train", 2, 1), ("train", 2, 5))  # (split, seed, index) of rsk synth's videos


def render_frames(folder: Path, videos=WAM_VIDEOS) -> Path:
    """The synthetic videos' frames, one after the other, as one RS-RGBD frame folder."""
    import cv2

    from rsk.captioner.synth import plan_video, render_video

    folder.mkdir(parents=True, exist_ok=True)
    i = 0
    for split, seed, index in videos:
        for bgr, _truth in render_video(plan_video(split, index, seed=seed)):
            cv2.imwrite(str(folder / f"{i}_rgb.png"), bgr)
            i += 1
    return folder


def caption_run(source: str, base: str, used: str, started: datetime) -> bytes:
    """One run captioned by the shipped model into an in-memory graph, as TriG."""
    from rsk.captioner.pipeline import caption_source
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    from rsk.kb.graph.recorder import record
    from rsk.kb.graph.sources import serialize

    clips = caption_source(source)
    graph = DynamicGraph(None, base=base, source=used, model=clips.model, fps=clips.fps, started=started)
    last = None
    for rec in record(clips, graph):
        last = rec
    clips.close()
    graph.finish(at=started + timedelta(seconds=round(last.observation.end + 1)))  # a fixed, plausible end
    return serialize(graph.store, "trig")


def main(out_dir: Path = ROOT / "examples") -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = datetime(2026, 12, 14, 9, 0, 0, tzinfo=timezone.utc)
    with tempfile.TemporaryDirectory(prefix="rsk-demo-") as tmp:
        frames = render_frames(Path(tmp) / "wam_grasp_pour_demo")
        (out_dir / "demo_graph.trig").write_bytes(
            caption_run(str(frames), "urn:rsk:run:demo-wam/", "urn:rsk:video:wam_grasp_pour_demo", t0))
    (out_dir / "demo_human.trig").write_bytes(
        caption_run(str(ROOT / "examples" / "pour.mp4"), "urn:rsk:run:demo-human/", "urn:rsk:video:pour",
                    t0.replace(hour=10)))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "examples")
