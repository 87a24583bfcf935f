"""Benchmark: SHACL validation of a one-hour stream graph, whole-graph and clip by clip.

    .venv/bin/python benchmarks/bench_shacl.py [--clips 7200] [--small 240] [--pyshacl-clips 30]

Generates a dynamic graph in the contract's model as TriG (window 30, stride 15 at 30 fps: 7,200
clips = one hour), with realistic grasp / hold / pour / release episodes of a WAM arm and a human
and a few captioning mistakes (a pour without its grasp, a release twice, a grasp the ontology does
not allow), and each clip's start state as rsk.kb.graph.dynamic_graph writes it
(rsk.kb.graph.state); and the same stream recorded the way `rsk caption` records it today (the
library's recorder: word senses per word, each clip's expected next step). Prints markdown tables: engines side by side (and the same graph without its
state, which `rsk validate` derives on load), then the per-clip cost of the streaming check.
"""
from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rdflib import Dataset, Graph, URIRef

from rsk.kb.graph.state import ClipEvent, RunState
from rsk.kb.rules.shacl import RS, StreamValidator, bundled_ontology, load_source, validate

BASE = "urn:rsk:run:bench/"
PREFIXES = """@prefix rs: <https://w3id.org/rsk/onto#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix xsd: <http://www.w3.org/2001/XMLSchema#> .
@prefix time: <http://www.w3.org/2006/time#> .
@prefix prov: <http://www.w3.org/ns/prov#> .
"""
CLASSES = {"wam": "WAMArm", "human": "HumanHand", "glass_cup": "GlassCup", "plastic_bottle": "PlasticBottle",
           "centric_bowl": "CentricBowl", "centric_mug": "CentricMug", "paper_cup": "PaperCup",
           "milk_can": "MilkCan", "oil_bottle": "OilBottle", "rice_bag": "RiceBag", "cold_water": "ColdWater",
           "cold_milk": "ColdMilk", "cold_oil": "ColdOil", "rice": "Rice", "hot_water": "HotWater",
           "glass_mug": "GlassMug", "empty": "Empty"}
ACTION = {"grasp": ("Grasping", "grasps"), "release": ("Releasing", "releases"), "pour": ("Pouring", "pours"),
          "hold": ("Holding", "holds"), "empty_move": ("EmptyMoving", "moves"), "none": ("NoAction", None)}
POURS = [("glass_cup", "cold_water", "centric_bowl"), ("plastic_bottle", "cold_milk", "centric_mug"),
         ("milk_can", "cold_milk", "glass_cup"), ("oil_bottle", "cold_oil", "centric_bowl"),
         ("glass_mug", "hot_water", "centric_mug")]
HUMAN_POURS = POURS + [("rice_bag", "rice", "centric_bowl")]


def episodes(n_clips: int, seed: int = 7) -> list[tuple]:
    """Captions as (action, agent, patient, source, destination), in clip order."""
    rng = random.Random(seed)
    out: list[tuple] = []
    while len(out) < n_clips:
        agent = rng.choice(("wam", "human"))
        src, sub, dst = rng.choice(POURS if agent == "wam" else HUMAN_POURS)
        mistake = rng.random()
        steps = [("none", None)] * rng.randint(1, 3) + [("empty_move", "empty")]
        if mistake > 0.04:  # 4% of episodes: the grasp was not seen
            steps += [("grasp", src)] * rng.randint(2, 3)
        steps += [("hold", src)] * rng.randint(1, 2) + [("pour", sub)] * rng.randint(2, 5)
        steps += [("hold", src)] + [("release", src)] * rng.randint(1, 2)
        if mistake < 0.02:  # 2%: a second release after something else
            steps += [("none", None), ("release", src)]
        for action, patient in steps:
            if action == "pour":
                out.append(("pour", agent, sub, src, dst))
            else:
                out.append((action, agent if action != "none" else None, patient, None, None))
    return out[:n_clips]


def stream_trig(n_clips: int, state: bool = True) -> str:
    parts = [PREFIXES, f"<{BASE}run> a rs:Run, prov:Activity ; rs:fps \"30.0\"^^xsd:double .\n"
                       f"<{BASE}clock> a time:TRS .\n"]
    run_state = RunState()
    for k, (action, agent, patient, source, dest) in enumerate(episodes(n_clips)):
        c, ev = f"<{BASE}clip/{k}>", f"<{BASE}clip/{k}/event>"
        cls, verb = ACTION[action]
        lines = [f"{ev} a rs:{cls} ; rs:observedIn {c} ."]
        for prop, token in (("hasAgent", agent), ("hasPatient", patient), ("hasSource", source),
                            ("hasDestination", dest)):
            if token:
                lines.append(f"{ev} rs:{prop} <{BASE}entity/{token}> .")
                lines.append(f"<{BASE}entity/{token}> a rs:{CLASSES[token]} ; rdfs:label \"{token}\" .")
        if verb and agent and patient:
            lines.append(f"<{BASE}entity/{agent}> rs:{verb} <{BASE}entity/{patient}> .")
        if action == "pour":
            lines.append(f"<{BASE}entity/{patient}> rs:pouredFrom <{BASE}entity/{source}> ; "
                         f"rs:pouredInto <{BASE}entity/{dest}> .")
        start, end = 15 * k, 15 * k + 29
        words = " ".join(w for w in (agent, action, patient) if w)
        parts.append(f"{c} {{\n" + "\n".join(lines) + "\n}\n")
        parts.append(
            f"{c} a rs:Clip ; rs:clipIndex {k} ; rs:inRun <{BASE}run> ; rs:startFrame {start} ; "
            f"rs:endFrame {end} ; rs:startSeconds \"{start / 30}\"^^xsd:double ; "
            f"rs:endSeconds \"{end / 30}\"^^xsd:double ; "
            f"rs:captionText \"{words}\" ; rs:confidence \"0.93\"^^xsd:double ; "
            f"rs:tokenProbabilities \"[0.99, 0.95, 0.9]\" ; prov:wasGeneratedBy <{BASE}run> ; "
            f"prov:wasAttributedTo <urn:rsk:model:0123456789ab> ; "
            f"time:hasBeginning {c[:-1]}/begin> ; time:hasEnd {c[:-1]}/end> .\n"
            f"{c[:-1]}/begin> time:inTimePosition {c[:-1]}/begin/position> .\n"
            f"{c[:-1]}/begin/position> time:numericPosition \"{start / 30}\"^^xsd:double ; "
            f"time:hasTRS <{BASE}clock> .\n"
            f"{c[:-1]}/end> time:inTimePosition {c[:-1]}/end/position> .\n"
            f"{c[:-1]}/end/position> time:numericPosition \"{end / 30}\"^^xsd:double ; "
            f"time:hasTRS <{BASE}clock> .\n"
        )
        roles = [(RS[p], f"{BASE}entity/{t}") for p, t in (("hasAgent", agent), ("hasPatient", patient),
                 ("hasSource", source), ("hasDestination", dest)) if t]
        text = run_state.clip(f"{BASE}clip/{k}", k, ClipEvent.of([RS[cls]], roles))
        if state:
            parts.append(text)
    return "".join(parts)


def timed(fn, *args, **kwargs):
    """(result, wall seconds, CPU seconds of this process): CPU time is what the code costs when
    the machine is shared; wall time is what a user waits on an idle one."""
    t, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t, time.process_time() - c


def command_time(argv: list[str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of a command run to its end (its output discarded)."""
    import resource
    import subprocess

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def captions(n_clips: int) -> list[str]:
    """The generated stream as command sentences (what the captioner would have said)."""
    out = []
    for action, agent, patient, source, dest in episodes(n_clips):
        if action == "none":
            out.append("none")
        elif action == "empty_move":
            out.append(f"{agent} empty_move")
        elif action == "pour":
            out.append(f"{agent} pour {patient} from {source} to {dest}")
        else:
            out.append(f"{agent} {action} {patient}")
    return out


def observations(n_clips: int):
    """The generated stream as the captioner hands it over today (rsk.clip.ClipObservation): each
    word with its class (a WordSense), as rsk caption records it."""
    from rsk.clip import ClipObservation, WordSense

    terms = {**{t: str(RS[c]) for t, c in CLASSES.items()}, **{a: str(RS[c]) for a, (c, _) in ACTION.items()}}
    for k, caption in enumerate(captions(n_clips)):
        tokens = tuple(caption.split())
        yield ClipObservation(k, 15 * k, 15 * k + 29, 15 * k / 30, (15 * k + 29) / 30, 30.0, tokens,
                              (0.93,) * len(tokens), words=tuple(WordSense(t, terms.get(t), 0.9) for t in tokens),
                              named_by="model")


class ScriptedExpectations:
    """A recorder consumer writing each clip's rs:expectedNext as `rsk caption --expect` does (the
    same expectation_lines), the expected step being the script's next one: the graph's shape and
    size without the online tracker's own cost, which the episodes section measures."""

    def __init__(self, graph, n_clips: int):
        from rsk.kb.episodes.grammar import TaskGrammar

        self.graph, self.grammar, self.script = graph, TaskGrammar.load(), episodes(n_clips)

    def __call__(self, rec) -> None:
        from rsk.kb.episodes.decoder import Expected, StepKey
        from rsk.kb.episodes.episode import expectation_lines

        k = rec.write.index
        if k + 1 >= len(self.script):
            return
        action, agent, patient, source, dest = self.script[k + 1]
        key = (StepKey(agent, action, source, patient, dest) if action == "pour"
               else StepKey(agent, action, patient if patient != "empty" else None))
        iri = str(rec.write.iri)
        lines = expectation_lines(iri, f"{iri}/next", Expected(key, 0.8), self.graph.base, self.grammar)
        self.graph.annotate("".join(line + " .\n" for line in lines))


def recorded(n_clips: int, on_clip=None):
    """The stream recorded as `rsk caption --emit trig` records it (rsk.kb.graph.recorder.record):
    clips with their word senses and each clip's expected next step (rs:expectedNext). Returns the
    in-memory store."""
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    from rsk.kb.graph.recorder import record
    from rsk.kb.graph.store import open_store

    store = open_store(None)
    dg = DynamicGraph(store, base=BASE, source="bench", model="urn:rsk:model:0123456789ab", fps=30.0)
    if on_clip is not None:
        dg.on_clip.append(on_clip)
    for _ in record(observations(n_clips), dg, [ScriptedExpectations(dg, n_clips)]):
        pass
    dg.finish()
    return store


def stream_check(n_clips: int, mode: str) -> list[tuple[float, float]]:
    """Per-clip (wall, CPU) seconds of the streaming check over the generated stream.

    mode "rules": StreamValidator.check_clip with the clip's parts only (the commonsense rules);
    "graph": check_clip with the clip's named graph and metadata (every shape);
    "write": check_write on what a DynamicGraph hands its on_clip hooks for captions alone;
    "recorded": the same for clips with word senses and expected next steps (`rsk caption --validate`
    today).
    """
    sv = StreamValidator()
    times = []
    graphs: dict[int, Graph] = {}
    if mode == "graph":  # each clip's named graph and metadata (time, state)
        data = Dataset()
        data.parse(data=stream_trig(n_clips), format="trig")
        for k in range(n_clips):
            graphs[k] = Graph()
            graphs[k] += data.graph(URIRef(f"{BASE}clip/{k}"))
        prefix = f"{BASE}clip/"
        for t in data.default_graph:
            if str(t[0]).startswith(prefix):
                k = int(str(t[0])[len(prefix):].split("/")[0])
                if k in graphs:
                    graphs[k].add(t)
    if mode == "recorded":
        writes = []
        recorded(n_clips, writes.append)
        for write in writes:
            t, c = time.perf_counter(), time.process_time()
            sv.check_write(write)
            times.append((time.perf_counter() - t, time.process_time() - c))
        return times
    if mode == "write":
        from rsk.kb.graph.dynamic_graph import DynamicGraph

        writes = []
        dg = DynamicGraph(None, base=BASE)
        dg.on_clip.append(writes.append)
        for k, caption in enumerate(captions(n_clips)):
            dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.93)
        for write in writes:
            t, c = time.perf_counter(), time.process_time()
            sv.check_write(write)
            times.append((time.perf_counter() - t, time.process_time() - c))
        return times
    for k, (action, agent, patient, source, dest) in enumerate(episodes(n_clips)):
        roles = {}
        for role, token in ((RS.hasAgent, agent), (RS.hasPatient, patient), (RS.hasSource, source),
                            (RS.hasDestination, dest)):
            if token:
                roles[role] = (URIRef(f"{BASE}entity/{token}"), RS[CLASSES[token]])
        t, c = time.perf_counter(), time.process_time()
        sv.check_clip(URIRef(f"{BASE}clip/{k}"), k, 15 * k / 30, (15 * k + 29) / 30, RS[ACTION[action][0]],
                      roles, graph=graphs.get(k))
        times.append((time.perf_counter() - t, time.process_time() - c))
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=7200)
    ap.add_argument("--small", type=int, default=240, help="clips for a smaller run of the default engine")
    ap.add_argument("--pyshacl-clips", type=int, default=30, help="clips for the pySHACL reference run")
    args = ap.parse_args(argv)
    bundled_ontology()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "stream.trig"
        path.write_text(stream_trig(args.clips))
        old = Path(tmp) / "stream-without-state.trig"
        old.write_text(stream_trig(args.clips, state=False))
        validate(Dataset().parse(data=stream_trig(20), format="trig"))  # warm imports
        report, wall, cpu = timed(validate, path)
        rows = [("auto (turbo), from the .trig file (load + validate)", args.clips, len(load_source(path)),
                 wall, cpu, len(report.results))]
        again, wall, cpu = timed(validate, old)
        assert [r.line() for r in again.results] == [r.line() for r in report.results]
        rows.append(("auto, the same graph without its state (derived on load)", args.clips,
                     len(load_source(old)), wall, cpu, len(again.results)))
        from rsk.kb.graph.sources import serialize

        today = Path(tmp) / "stream-as-recorded.trig"
        today.write_bytes(serialize(recorded(args.clips), "trig"))
        rep, wall, cpu = timed(validate, today)
        rows.append(("auto, the stream as `rsk caption` records it today (word senses, expected next; load + validate)",
                     args.clips, len(load_source(today)), wall, cpu, len(rep.results)))
        wall, cpu = command_time([str(Path(sys.executable).parent / "rsk"), "validate", str(today)])
        rows.append(("`rsk validate` of that file, the whole process (start-up, load, validate, report)",
                     args.clips, rows[-1][2], wall, cpu, len(rep.results)))
        for engine, n in (("auto", args.small), ("auto", args.pyshacl_clips), ("pyshacl", args.pyshacl_clips)):
            small = Path(tmp) / f"small{n}.trig"
            small.write_text(stream_trig(n))
            rep, wall, cpu = timed(validate, small, engine=engine)
            rows.append((engine, n, len(load_source(small)), wall, cpu, len(rep.results)))
    print("| engine | clips | quads | wall (s) | CPU (s) | CPU ms / clip | results |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, n, triples, wall, cpu, results in rows:
        print(f"| {name} | {n} | {triples} | {wall:.2f} | {cpu:.2f} | {1000 * cpu / n:.2f} | {results} |")
    rules_only = stream_check(args.clips, "rules")
    graph = stream_check(min(args.clips, 1000), "graph")
    written = stream_check(min(args.clips, 1000), "write")
    today = stream_check(min(args.clips, 1000), "recorded")
    print("\n| streaming check | clips | median wall (ms) | p95 wall (ms) | median CPU (ms) | p95 CPU (ms) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, ts in (("commonsense rules only (`check_clip` without graph)", rules_only),
                     ("every shape on the clip's triples and state (`check_clip` with graph)", graph),
                     ("every shape on a DynamicGraph's clip, captions alone (`check_write`)", written),
                     ("every shape on a recorded clip with word senses (`check_write`, as `rsk caption --validate`)", today)):
        wall = sorted(1000 * w for w, _ in ts)
        cpu = sorted(1000 * c for _, c in ts)
        p95 = int(0.95 * len(ts))
        print(f"| {name} | {len(ts)} | {statistics.median(wall):.3f} | {wall[p95]:.3f} | "
              f"{statistics.median(cpu):.3f} | {cpu[p95]:.3f} |")
    print(f"\n(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs while this ran)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
