"""Write the example dynamic graphs of docs/queries.md through rsk's own API.

    .venv/bin/python tools/make_demo_graph.py        # -> examples/demo_graph.trig, examples/demo_human.trig

Two short runs captioned at 30 fps with the authors' clip sampling (30-frame window, a clip every
15 frames): a WAM pouring water and then milk, and a human pouring hot water. The captions are the
kind the RS-RGBD command language produces; fixed base IRIs keep the examples stable.
"""
from __future__ import annotations

import sys
from datetime import datetime, timezone
from pathlib import Path

from rsk.kb.graph.dynamic_graph import DynamicGraph, model_iri
from rsk.kb.graph.sources import serialize

WAM = [
    ("none", 2),
    ("wam empty_move", 1),
    ("wam grasp glass_cup", 3),
    ("wam hold glass_cup with cold_water", 2),
    ("wam pour cold_water from glass_cup to centric_bowl", 4),
    ("wam hold glass_cup", 1),
    ("wam release glass_cup", 2),
    ("wam grasp plastic_bottle", 2),
    ("wam pour cold_milk from plastic_bottle to centric_mug", 3),
    ("wam release plastic_bottle", 2),
    ("none", 1),
]
HUMAN = [
    ("human grasp paper_cup", 2),
    ("human hold paper_cup with hot_water", 1),
    ("human pour hot_water from paper_cup to glass_mug", 3),
    ("human release paper_cup", 1),
    ("human point to rice_bag", 2),
]
FPS, WINDOW, STRIDE = 30.0, 30, 15


def build(captions: list[tuple[str, int]], base: str, source: str, started: datetime) -> bytes:
    dg = DynamicGraph(None, base=base, source=source, model=model_iri(b"rsk demo captioner"),
                      fps=FPS, started=started)
    k = 0
    for text, repeat in captions:
        for _ in range(repeat):
            start = k * STRIDE
            dg.add_clip(text, start, start + WINDOW - 1, FPS, confidence=round(0.97 - 0.01 * (k % 5), 2),
                        wallclock_start=started.replace(microsecond=0) if k == 0 else None)
            k += 1
    return serialize(dg.store, "trig")


def main(out_dir: Path = Path("examples")) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = datetime(2026, 12, 14, 9, 0, 0, tzinfo=timezone.utc)
    (out_dir / "demo_graph.trig").write_bytes(
        build(WAM, "urn:rsk:run:demo-wam/", "urn:rsk:video:wam_grasp_pour_1", t0))
    (out_dir / "demo_human.trig").write_bytes(
        build(HUMAN, "urn:rsk:run:demo-human/", "urn:rsk:video:human_grasp_pour_1", t0.replace(hour=10)))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples"))
