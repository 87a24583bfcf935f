"""`rsk caption` of a 1-second 640x480 video as a new process: wall and CPU time, and what it imports.

    .venv/bin/python benchmarks/bench_startup.py --repeat 5                       # prints markdown tables
    .venv/bin/python benchmarks/bench_startup.py --repeat 5 --baseline OLD_TREE   # OLD_TREE's rows beside

Each row is a fresh `rsk caption VIDEO --out FILE` process (Python start, imports, the checkpoint,
the backbone session, 30 frames, one clip, the ontology, the graph written), with the exported ONNX
files cached as they are after a first run (an untimed warm-up run of every row makes them). Three
1-second videos:

- familiar: examples/pour.mp4 (rendered like the training data) cut to its first 30 frames and
  scaled to 640 x 480;
- made scene: a textured 640 x 480 scene with moving shapes (bench_caption.make_video), with the
  shipped checkpoint (which finds it familiar enough to keep its own words: see the table of who
  named each clip);
- made scene, perception: the same video with the shipped checkpoint given statistics by which every
  clip is unfamiliar (and a calibration that trusts its own words at 1e-9), so the clip goes through
  perception (the ImageNet region scorer, the hand models on LiteRT, optical flow) and is named
  through the ontology: the most `rsk caption` does for a clip, as for real camera footage.

`--runtime torch` of the familiar video is the PyTorch path beside them. CPU is user + system seconds
of the process, the figure that does not depend on the load. The import tables run `python -X
importtime` on `rsk caption` (both videos), `rsk caption --help`, `rsk reason` and `rsk sparql`, and
give each heavy package's cumulative import seconds, or "-" where the command never imported it.

`--baseline TREE` times the same rows of another checkout (`git archive COMMIT | tar -x -C TREE`)
with the same interpreter and packages, interleaved with this tree's, so that both see the same load.
Both trees' modules are byte-compiled first, as an installed package is.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))
PACKAGE_DIRS = ("kb", "captioner", "cli", "ontology", "shapes")  # rsk.<name> lives in <name>/ (pyproject)
HEAVY = ("torch", "onnxruntime", "cv2", "numpy", "rdflib", "networkx", "pyoxigraph", "typer", "tqdm",
         "ai_edge_litert", "rsk.captioner.perception", "rsk.kb.episodes")

# `rsk ARGS` from a given tree: "-" for the installed (editable) package, else a folder laid out as
# the package (see shim()), put first on the path with the editable finder taken out.
LAUNCH = """
import sys
tree = sys.argv[1]
if tree != "-":
    sys.meta_path[:] = [f for f in sys.meta_path if "__editable__" not in repr(f)]
    sys.path.insert(0, tree)
sys.argv = ["rsk", *sys.argv[2:]]
from rsk.cli.launch import main
main()
"""


def shim(tree: Path, work: Path) -> Path:
    """A folder where `rsk` is importable from TREE as the package maps it (rsk.kb = TREE/kb, ...)."""
    out = work / "shim"
    shutil.copytree(tree / "rsk", out / "rsk")
    for name in PACKAGE_DIRS:
        (out / "rsk" / name).symlink_to(tree / name)
    return out


def compiled(tree: Path) -> None:
    """Byte-compile a tree's modules, as `pip install` does (PYTHONDONTWRITEBYTECODE would skip it)."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", *[str(tree / d) for d in ("rsk", *PACKAGE_DIRS)]],
                   check=True, stdout=subprocess.DEVNULL)


def timed(argv: list[str]) -> tuple[float, float, str]:
    """Wall seconds, CPU seconds (user + system of the child) and stderr of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):  # 1: a finding (rsk reason, a violation), not a failure
        raise SystemExit(f"{' '.join(argv)} failed:\n{proc.stderr[-3000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), proc.stderr


def import_times(stderr: str) -> dict[str, float]:
    """Cumulative import seconds of each HEAVY package (with what it imported) from `-X importtime`
    output: the outermost imports of the package or its modules, summed."""
    stack: list[tuple[int, str, float, list]] = []  # the lines come children first, indented by depth
    for line in stderr.splitlines():
        parts = line.split("|")
        if not line.startswith("import time:") or len(parts) != 3 or not parts[1].strip().isdigit():
            continue
        depth = (len(parts[2]) - len(parts[2].lstrip()) - 1) // 2
        children = []
        while stack and stack[-1][0] > depth:
            children.insert(0, stack.pop())
        stack.append((depth, parts[2].strip(), int(parts[1]) / 1e6, children))
    out: dict[str, float] = {}

    def walk(node) -> None:
        _, name, seconds, children = node
        for heavy in HEAVY:
            if name == heavy or name.startswith(heavy + "."):
                out[heavy] = out.get(heavy, 0.0) + seconds
                return
        for child in children:
            walk(child)

    for root in stack:
        walk(root)
    return out


def familiar_video(path: Path) -> Path:
    """examples/pour.mp4's first 30 frames at 640 x 480."""
    import cv2

    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    cap = cv2.VideoCapture(str(ROOT / "examples" / "pour.mp4"))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), cap.get(cv2.CAP_PROP_FPS) or 30.0, (640, 480))
    for _ in range(30):
        ok, frame = cap.read()
        if not ok:
            break
        writer.write(cv2.resize(frame, (640, 480), interpolation=cv2.INTER_LINEAR))
    writer.release()
    return path


def everything_unfamiliar(folder: Path) -> Path:
    """The shipped checkpoint with familiarity statistics by which no clip is familiar (energy >= 0 > p99)
    and a calibration that trusts its own sentence at sigmoid(-20): every clip goes through perception.
    Named by the shipped checkpoint's hash, so a new shipped checkpoint makes a new one."""
    import numpy as np
    import torch

    from rsk.captioner.backbone import file_sha256
    from rsk.captioner.familiarity import validation_statistics
    from rsk.captioner.runtime import default_checkpoint

    path = folder / f"everything-unfamiliar-{file_sha256(default_checkpoint())[:12]}.pt"
    if path.exists():
        return path
    ckpt = torch.load(default_checkpoint(), weights_only=True)
    channels = int(ckpt["backbone"]["feature_shape"][0]) if "backbone" in ckpt else 112
    weight = np.zeros((4, channels), np.float32)
    weight[:, :4] = np.eye(4)
    stats = validation_statistics([0.0, 0.0, 0.0], weight, np.zeros(4))
    stats.update(p50=-2.0, p99=-1.0)
    ckpt.setdefault("info", {})["familiarity"] = stats
    ckpt["info"]["calibration"] = {"a": 0.0, "c": 0.0, "b": -20.0, "clips": 1, "right": 1}
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ckpt, path)
    return path


def main(argv: list[str] | None = None) -> None:
    from bench_caption import make_video

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout whose rows to time beside")
    parser.add_argument("--baseline-name", default="baseline", help="what to call it in the tables")
    parser.add_argument("--no-torch", action="store_true", help="leave out the --runtime torch row")
    parser.add_argument("--long", type=int, default=0, metavar="FRAMES",
                        help="also time whole runs over the made scene this long, with frames/s (throughput)")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="rsk-bench-startup-"))
    bench = ROOT / "build" / "bench"
    familiar = familiar_video(bench / "pour_640x480_30.mp4")
    unfamiliar = make_video(bench / "caption_640x480_30.mp4", 30)
    perceiving = everything_unfamiliar(bench)
    out = work / "one.trig"
    trees = {"this tree": "-"}
    compiled(ROOT)
    if args.baseline is not None:
        compiled(args.baseline.resolve())
        trees[args.baseline_name] = str(shim(args.baseline.resolve(), work))

    def rsk(tree: str, *words: str) -> list[str]:
        return [sys.executable, "-c", LAUNCH, tree, *words]

    caption = ("caption", "--out", str(out), "--no-progress")
    commands = {
        "`python -c pass`": lambda tree: [sys.executable, "-c", "pass"],
        "`rsk --help`": lambda tree: rsk(tree, "--help"),
        "`rsk caption` familiar 1 s": lambda tree: rsk(tree, caption[0], str(familiar), *caption[1:]),
        "`rsk caption` made scene 1 s":
            lambda tree: rsk(tree, caption[0], str(unfamiliar), *caption[1:]),
        "`rsk caption` made scene 1 s, perception on every clip":
            lambda tree: rsk(tree, caption[0], str(unfamiliar), *caption[1:], "--checkpoint", str(perceiving)),
    }
    if args.long:
        long_video = make_video(bench / f"caption_640x480_{args.long}.mp4", args.long)
        commands[f"`rsk caption` made scene {args.long} frames"] = \
            lambda tree: rsk(tree, caption[0], str(long_video), *caption[1:])
        commands[f"`rsk caption` made scene {args.long} frames, perception on every clip"] = \
            lambda tree: rsk(tree, caption[0], str(long_video), *caption[1:], "--checkpoint", str(perceiving))
    rows: dict[str, list[str]] = {}
    for name, make in commands.items():
        for label, tree in trees.items():
            if name == "`python -c pass`" and tree != "-":
                continue
            rows[name if len(trees) == 1 or tree == "-" and name == "`python -c pass`" else f"{name}, {label}"] = make(tree)
    if not args.no_torch:
        rows["`rsk caption` familiar 1 s, `--runtime torch`"] = rsk("-", caption[0], str(familiar), *caption[1:],
                                                                     "--runtime", "torch")
    for argv_ in rows.values():  # warm: exports, caches and the OS file cache
        timed(argv_)
    load = os.getloadavg()[0]
    results: dict[str, list[tuple[float, float]]] = {}
    for _ in range(args.repeat):  # interleaved, so load changes hit every row alike
        for name, argv_ in rows.items():
            results.setdefault(name, []).append(timed(argv_)[:2])
    after = os.getloadavg()[0]

    graph = work / "query.trig"
    timed(rsk("-", caption[0], str(familiar), "--out", str(graph), "--no-progress"))
    probes = {
        "caption familiar": (caption[0], str(familiar), *caption[1:]),
        "caption, perception": (caption[0], str(unfamiliar), *caption[1:], "--checkpoint", str(perceiving)),
        "caption --help": ("caption", "--help"),
        "reason": ("reason",),
        "sparql": ("sparql", str(graph), "--file", str(ROOT / "examples" / "queries" / "glass_cup.rq")),
    }
    imports: dict[tuple[str, str], dict[str, float]] = {}
    for label, tree in trees.items():
        for name, words in probes.items():
            stderr = timed([sys.executable, "-X", "importtime", "-c", LAUNCH, tree, *words])[2]
            imports[(label, name)] = import_times(stderr)

    print(f"{os.cpu_count()} CPU cores; load average (1 min) {load:.2f} before, {after:.2f} after; "
          f"{args.repeat} runs per row, interleaved")
    print()
    print("| process | median wall s | best wall s | median CPU s | frames/s (median wall) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, values in results.items():
        walls, cpus = [w for w, _ in values], [c for _, c in values]
        frames = args.long if f" {args.long} frames" in name else 30 if "1 s" in name else None
        rate = f"{frames / statistics.median(walls):.0f}" if frames else ""
        print(f"| {name} | {statistics.median(walls):.2f} | {min(walls):.2f} | {statistics.median(cpus):.2f} | {rate} |")
    print()
    print("What the model made of each video (this tree; `--emit jsonl`):")
    print()
    print("| video, checkpoint | clips | named by | familiarity |")
    print("| --- | ---: | --- | ---: |")
    import json

    for name, extra in (("familiar, shipped", (str(familiar),)), ("made scene, shipped", (str(unfamiliar),)),
                        ("made scene, everything unfamiliar", (str(unfamiliar), "--checkpoint", str(perceiving)))):
        lines = work / "clips.jsonl"
        timed(rsk("-", "caption", *extra, "--emit", "jsonl", "--out", str(lines), "--no-progress"))
        records = [json.loads(line) for line in lines.read_text().splitlines() if line.strip()]
        named = sorted({r.get("named_by") or "?" for r in records})
        known = [r["familiarity"] for r in records if r.get("familiarity") is not None]
        print(f"| {name} | {len(records)} | {', '.join(named)} | "
              f"{'none' if not known else f'{min(known):.2f}-{max(known):.2f}'} |")
    for label in trees:
        print()
        print(f"`python -X importtime`, {label}: cumulative import seconds of each package; - = never imported")
        print()
        print("| package | " + " | ".join(f"`rsk {name}`" for name in probes) + " |")
        print("| --- | " + " | ".join("---:" for _ in probes) + " |")
        for heavy in HEAVY:
            cells = [imports[(label, name)].get(heavy) for name in probes]
            print(f"| {heavy} | " + " | ".join("-" if c is None else f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
