"""The synthetic evaluation videos the episode benchmarks read, rendered on first use.

    data = evaluation_videos(args.data)   # build/eval unless given; rendered there when it holds none

The 10 `stream` and 10 `complex` evaluation videos of seed 0 (`rsk synth -o DIR --videos 10 --split S
--emit mp4`, as docs/benchmarks.md "Episodes" lists), so `make bench` runs without a prepared folder.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "build" / "eval"
SPLITS = ("stream", "complex")


def evaluation_videos(data: Path | None) -> Path:
    data = Path(data) if data is not None else DEFAULT
    rsk = Path(sys.executable).with_name("rsk")
    for split in SPLITS:
        if not any(data.glob(f"eval_*_{split}/*/semantics/command.txt")):
            print(f"rendering the {split} evaluation videos into {data} (rsk synth, seed 0)", file=sys.stderr)
            done = subprocess.run([str(rsk), "synth", "-o", str(data), "--videos", "10", "--split", split,
                                   "--emit", "mp4", "--seed", "0"], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True)
            if done.returncode != 0:
                sys.exit(f"rsk synth failed:\n{done.stderr[-2000:]}")
    return data
