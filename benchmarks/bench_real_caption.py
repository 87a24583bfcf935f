"""`rsk caption` end to end on 640 x 480 video, with and without real-video perception, in one run.

    .venv/bin/python benchmarks/bench_real_caption.py [--previous OLD.pt] [--real CLIP.mp4]

Each row is the whole `rsk caption VIDEO --emit nquads -o FILE` process (start-up, decoding, backbone,
model, perception when it runs, graph writes), timed by its wall clock, best of `--repeat`:

- a familiar video (examples/pour.mp4, rendered like the training data, scaled to 640 x 480): the
  model's own words, perception never runs;
- a made video (a textured 640 x 480 scene with moving shapes, made here; the shipped model finds
  most of its clips familiar, so perception runs on few of them);
- `--real CLIP` (repeatable): a real camera clip scaled to 640 x 480, which the shipped model finds
  unfamiliar: every clip is measured by perception (the ImageNet head over the frame, the hand
  detector, optical flow) and named through the ontology;
- the same two with `--no-perception`, and with `--previous` (the checkpoint shipped before real-video
  perception, which cannot tell familiar from unfamiliar and always keeps its words);
- `--baseline TREE` (another checkout, `git archive COMMIT | tar -x -C TREE`): the default model's row
  of every video run by that tree's code as well, in the same run (bench_startup.py's shim).
Frames/s counts the video's frames over the process's best wall time. The CPU column is the process's
user + system time (median), which a busy machine does not inflate as it does the wall time; with
`--baseline`, the two trees' runs alternate, so a change of load falls on both.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_caption import make_video  # noqa: E402  the textured 640 x 480 test scene
from bench_startup import LAUNCH, compiled, shim  # noqa: E402  another tree's code, run as `rsk`


def scaled(src: Path, dst: Path, size=(640, 480)) -> Path:
    import cv2

    if dst.exists():
        return dst
    cap = cv2.VideoCapture(str(src))
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    writer = cv2.VideoWriter(str(dst), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        writer.write(cv2.resize(frame, size, interpolation=cv2.INTER_LINEAR))
    writer.release()
    return dst


def frame_count(path: Path) -> int:
    import cv2

    return int(cv2.VideoCapture(str(path)).get(cv2.CAP_PROP_FRAME_COUNT))


def run(video: Path, out: Path, *extra: str, tree: str | None = None) -> tuple[float, float]:
    """(wall s, CPU s) of one whole `rsk caption` process."""
    words = ["caption", str(video), "--emit", "nquads", "-o", str(out), "--no-progress", *extra]
    argv = [str(Path(sys.executable).with_name("rsk")), *words] if tree is None else \
        [sys.executable, "-c", LAUNCH, tree, *words]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def summary(name: str, label: str, n: int, times: list[tuple[float, float]]) -> tuple:
    best = min(w for w, _ in times)
    return (name, label, n, best, statistics.median(w for w, _ in times), statistics.median(c for _, c in times), n / best)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--previous", type=Path, default=None, help="the checkpoint shipped before (a row of its own)")
    parser.add_argument("--real", type=Path, action="append", default=[],
                        help="a real camera clip to time as well, scaled to 640x480 (repeatable)")
    parser.add_argument("--frames", type=int, default=450, help="frames of the made unfamiliar video")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout whose default rows to time beside")
    parser.add_argument("--baseline-name", default="baseline", help="what to call it in the table")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="rsk-bench-real-"))
    tree = None
    if args.baseline is not None:
        compiled(args.baseline.resolve())
        tree = str(shim(args.baseline.resolve(), work))
    videos = {"familiar (examples/pour.mp4 at 640x480)": scaled(ROOT / "examples" / "pour.mp4", work / "pour640.mp4"),
              "made textured scene, 640x480": make_video(work / "scene.mp4", args.frames)}
    for clip in args.real:
        videos[f"real ({clip.name} at 640x480)"] = scaled(clip, work / f"real-{clip.stem}.mp4")
    rows = []
    configs = [("default model", ()), ("default model, --no-perception", ("--no-perception",))]
    if args.previous is not None:
        configs.append(("previous checkpoint", ("--checkpoint", str(args.previous))))
    run(videos[next(iter(videos))], work / "warm.nq")  # exports and caches once, outside the timings
    for name, video in videos.items():
        n = frame_count(video)
        for label, extra in configs:
            ours, theirs = [], []
            for _ in range(args.repeat):  # the other tree's code runs the same command, alternately
                ours.append(run(video, work / "out.nq", *extra))
                if tree is not None and label == "default model":
                    theirs.append(run(video, work / "out.nq", *extra, tree=tree))
            rows.append(summary(name, label, n, ours))
            if theirs:
                rows.append(summary(name, f"default model, {args.baseline_name}", n, theirs))
    print(f"| video | configuration | frames | wall s (best of {args.repeat}) | wall s (median) | CPU s (median) "
          "| frames/s (best) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, label, n, best, median, cpu, fps in rows:
        print(f"| {name} | {label} | {n} | {best:.1f} | {median:.1f} | {cpu:.1f} | {fps:.0f} |")


if __name__ == "__main__":
    main()
