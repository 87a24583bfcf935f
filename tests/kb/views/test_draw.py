"""rsk.kb.views.draw: scenes merged over clips, DOT, SVG and PNG through Graphviz, and `rsk draw`."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from rdflib import Dataset, Graph
from typer.testing import CliRunner

from rsk.cli.main import app
from rsk.errors import RenderError, UsageError
from rsk.kb.views import draw as kdraw

BASE = "urn:rsk:run:20261214T160500Z-3fa2c1/"
needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed (apt-get install graphviz)")

# Two tasks in turn, each a grasp -> hold -> pour -> release sequence of four clips.
TASKS = (
    ("wam", "WAMArm", "glass_cup", "GlassCup", "cold_water", "ColdWater", "centric_bowl", "CentricBowl"),
    ("wam", "WAMArm", "plastic_bottle", "PlasticBottle", "cold_milk", "ColdMilk", "glass_mug", "GlassMug"),
)
STEPS = (("Grasping", "grasps", "grasp"), ("Holding", "holds", "hold"),
         ("Pouring", "pours", "pour"), ("Releasing", "releases", "release"))

ONTOLOGY = """
    rs:GlassCup rdfs:subClassOf rs:Cup , [ a owl:Restriction ; owl:onProperty rs:hasMaterial ; owl:someValuesFrom rs:Glass ] .
    rs:Cup rdfs:subClassOf rs:Container . rs:GlassMug rdfs:subClassOf rs:Mug . rs:Mug rdfs:subClassOf rs:Container .
    rs:CentricBowl rdfs:subClassOf rs:Bowl . rs:Bowl rdfs:subClassOf rs:Container .
    rs:PlasticBottle owl:equivalentClass [ owl:intersectionOf ( rs:Bottle
        [ a owl:Restriction ; owl:onProperty rs:hasMaterial ; owl:someValuesFrom rs:Plastic ] ) ] .
    rs:Bottle rdfs:subClassOf rs:Container . rs:Container rdfs:subClassOf rs:PhysicalObject .
    rs:ColdWater rdfs:subClassOf rs:Water . rs:ColdMilk rdfs:subClassOf rs:Milk .
    rs:Water rdfs:subClassOf rs:FluidFood . rs:Milk rdfs:subClassOf rs:FluidFood .
    rs:FluidFood rdfs:subClassOf rs:Food . rs:Food rdfs:subClassOf rs:Substance .
    rs:WAMArm rdfs:subClassOf rs:Manipulator .
"""


def demo_trig(n: int, base: str = BASE, clip_seconds: float = 1.0, attention: list[str] | None = None) -> str:
    """TriG of an n-clip run in the contract's data model (clip graphs, metadata, ontology graph)."""
    out = [
        "@prefix rs: <https://w3id.org/rsk/onto#> .",
        "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .",
        "@prefix owl: <http://www.w3.org/2002/07/owl#> .",
        "@prefix xsd: <http://www.w3.org/2001/XMLSchema#> .",
        "@prefix prov: <http://www.w3.org/ns/prov#> .",
        f"@prefix e: <{base}entity/> .",
        f"<{base}run> a rs:Run, prov:Activity ; rs:fps 30.0 .",
        f"<{base}ontology> {{ {ONTOLOGY} }}",
    ]
    for k in range(n):
        agent, agent_cls, src, src_cls, sub, sub_cls, dst, dst_cls = TASKS[(k // 4) % len(TASKS)]
        action, edge, verb = STEPS[k % 4]
        clip, ev = f"<{base}clip/{k}>", f"<{base}clip/{k}/event>"
        start, end = k * clip_seconds, k * clip_seconds + clip_seconds
        if verb == "pour":
            caption = f"{agent} pour {sub} from {src} to {dst}"
            body = (f"{ev} a rs:Pouring ; rs:hasAgent e:{agent} ; rs:hasPatient e:{sub} ; rs:hasSource e:{src} ; "
                    f"rs:hasDestination e:{dst} ; rs:observedIn {clip} .\n"
                    f"e:{agent} rs:pours e:{sub} . e:{sub} rs:pouredFrom e:{src} ; rs:pouredInto e:{dst} .\n"
                    f"e:{sub} a rs:{sub_cls} ; rdfs:label \"{sub}\" . e:{dst} a rs:{dst_cls} ; rdfs:label \"{dst}\" .")
        else:
            caption = f"{agent} {verb} {src}"
            body = (f"{ev} a rs:{action} ; rs:hasAgent e:{agent} ; rs:hasPatient e:{src} ; rs:observedIn {clip} .\n"
                    f"e:{agent} rs:{edge} e:{src} .")
        body += f"\ne:{agent} a rs:{agent_cls} ; rdfs:label \"{agent}\" . e:{src} a rs:{src_cls} ; rdfs:label \"{src}\" ."
        out.append(f"{clip} {{\n{body}\n}}")
        conf = 0.5 + 0.49 * ((k * 37) % 100) / 100
        meta = (f"{clip} a rs:Clip ; rs:clipIndex {k} ; rs:inRun <{base}run> ; rs:startFrame {k * 30} ; "
                f"rs:endFrame {k * 30 + 29} ; rs:startSeconds \"{start}\"^^xsd:double ; "
                f"rs:endSeconds \"{end}\"^^xsd:double ; rs:fps \"30.0\"^^xsd:double ; "
                f"rs:captionText \"{caption}\" ; rs:confidence \"{conf:.3f}\"^^xsd:double ; "
                f"prov:wasGeneratedBy <{base}run>")
        if attention:
            meta += f' ; rs:attentionFile "{attention[k % len(attention)]}"'
        out.append(meta + " .")
    return "\n".join(out) + "\n"


def write_demo(path: Path, n: int, **kw) -> Path:
    path.write_text(demo_trig(n, **kw))
    return path


@pytest.fixture
def small(tmp_path: Path) -> Path:
    return write_demo(tmp_path / "small.trig", 4)


@pytest.fixture
def window(tmp_path: Path) -> Path:
    return write_demo(tmp_path / "window.trig", 100)


def test_generator_is_valid_trig():
    ds = Dataset()
    ds.parse(data=demo_trig(8), format="trig")
    assert len(list(ds.graphs())) == 8 + 2  # 8 clips, the ontology graph, the default graph


def test_clips_are_read_in_time_order(small: Path):
    clips = kdraw.read_clips(kdraw.read_quads(small))
    assert [c.index for c in clips] == [0, 1, 2, 3]
    assert clips[2].caption == "wam pour cold_water from glass_cup to centric_bowl"
    assert clips[3].start == 3.0 and clips[3].end == 4.0
    assert 0.0 <= clips[0].confidence <= 1.0


def test_select_at_and_between(window: Path):
    clips = kdraw.read_clips(kdraw.read_quads(window))
    chosen, words = kdraw.select_clips(clips, at=10.5)
    assert [c.index for c in chosen] == [10] and "10.5" in words
    chosen, _ = kdraw.select_clips(clips, between=(10.2, 12.5))
    assert [c.index for c in chosen] == [10, 11, 12]
    with pytest.raises(UsageError, match="spans 0.00–100.00 s"):
        kdraw.select_clips(clips, between=(200, 300))
    with pytest.raises(UsageError, match="not both"):
        kdraw.select_clips(clips, at=1, between=(1, 2))


def test_kinds_come_from_the_class_hierarchy(small: Path):
    data = kdraw.read_quads(small)
    scene = kdraw.build_scene(data, kdraw.read_clips(data), "t")
    kinds = {n.label: n.kind for n in scene.nodes.values()}
    assert kinds["wam"] == "manipulator"
    assert kinds["glass_cup"] == "object"
    assert kinds["centric_bowl"] == "object"
    assert kinds["cold_water"] == "substance"
    assert kinds["Pouring"] == "action" and kinds["Grasping"] == "action"
    assert kinds["GlassCup"] == "class" and kinds["Container"] == "class"
    groups = {(e.predicate, e.group) for e in scene.edges.values()}
    assert {("grasps", "command"), ("pouredInto", "pour"), ("hasAgent", "role"), ("a", "type"),
            ("subClassOf", "subclass"), ("hasMaterial some", "restriction")} <= groups


def test_dot_of_small_graph_has_nodes_edges_legend_title(small: Path):
    dot = kdraw.draw(small, fmt="dot").decode()
    assert dot.startswith("digraph rsk {")
    assert re.search(r'e_wam -> e_glass_cup \[label="grasps\\n0\.0–1\.0 s"', dot)
    assert "cluster_legend" in dot and 'label="Legend"' in dot
    assert "4 clips (0–3) · 0.00–4.00 s" in dot
    assert 'class="rsk_manipulator"' in dot and 'shape="hexagon"' in dot


def test_window_of_100_clips_merges_edges(window: Path):
    dot = kdraw.draw(window, fmt="dot").decode()
    grasps = re.findall(r"e_wam -> e_glass_cup \[label=\"grasps([^\"]*)\"", dot)
    # 100 clips: 13 cycles on the cup (clips 0-3, 8-11, ..., 96-99): one edge, counted, with its span.
    assert grasps == [" ×13\\n0.0–97.0 s"]
    assert dot.count("e_wam -> e_glass_cup") == 3  # grasps, holds, releases: once each
    assert "Pouring\\n25 clips · 2.0–99.0 s" in dot
    # Both tasks appear in the first 8 clips: 92 more clips add no node and no edge.
    first8 = kdraw.draw(window, between=(0, 7.5), fmt="dot").decode()
    assert dot.count(" -> ") == first8.count(" -> ")
    assert dot.count("];") == first8.count("];")


def test_flattened_graph_keeps_clip_links(tmp_path: Path, small: Path):
    ds = Dataset()
    ds.parse(small, format="trig")
    flat = tmp_path / "flat.ttl"
    g = Graph()
    for s, p, o, _ in ds.quads():
        g.add((s, p, o))
    flat.write_text(g.serialize(format="turtle"))
    dot = kdraw.draw(flat, fmt="dot").decode()
    assert 'e_cold_water -> e_centric_bowl [label="pouredInto\\n2.0–3.0 s"' in dot


@needs_dot
def test_svg_of_small_graph(small: Path):
    svg = kdraw.draw(small, fmt="svg").decode()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    for kind in ("manipulator", "object", "substance", "action", "class"):
        assert f'class="node rsk_{kind}"' in svg
    assert 'class="edge rsk_command"' in svg and 'class="edge rsk_subclass"' in svg
    assert 'id="legend"' in svg and ">Legend<" in svg
    assert ">glass_cup<" in svg and ">wam<" in svg


@needs_dot
def test_png_and_sfdp(small: Path):
    png = kdraw.draw(small, fmt="png", layout="sfdp")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_graphviz_is_one_line(monkeypatch: pytest.MonkeyPatch, small: Path):
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(RenderError, match=r"apt-get install graphviz"):
        kdraw.draw(small, fmt="svg")


def test_bad_format_and_layout(small: Path):
    with pytest.raises(UsageError, match="svg, png, dot"):
        kdraw.draw(small, fmt="gif")
    with pytest.raises(UsageError, match="dot, sfdp"):
        kdraw.draw(small, layout="neato")


@needs_dot
def test_cli_draw_writes_svg(tmp_path: Path, window: Path):
    out = tmp_path / "g.svg"
    result = CliRunner().invoke(app, ["draw", str(window), "--between", "10", "20", "-o", str(out)])
    assert result.exit_code == 0, result.output
    svg = out.read_text()
    assert "10 clips (10–19)" in svg and "10–20 s" in svg


def test_cli_draw_errors(tmp_path: Path, small: Path):
    runner = CliRunner()
    result = runner.invoke(app, ["draw", str(tmp_path / "missing.trig"), "-o", str(tmp_path / "x.svg")])
    assert result.exit_code == 3 and "missing.trig" in result.output
    result = runner.invoke(app, ["draw", str(small), "-o", str(tmp_path / "x.gif")])
    assert result.exit_code == 2 and "svg, png, dot" in result.output
    result = runner.invoke(app, ["draw", str(small), "--at", "99", "--between", "1", "2", "-o", str(tmp_path / "x.dot")])
    assert result.exit_code == 2 and "not both" in result.output
    assert not (tmp_path / "x.dot").exists()


def test_draws_what_the_dynamic_graph_writes():
    """The real writer's output (rsk.kb.graph.dynamic_graph) straight from its store, no file between."""
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    captions = ["human grasp glass_cup", "human pour cold_water from glass_cup to centric_bowl",
                "human release glass_cup", "none"]
    dg = DynamicGraph(None, base="urn:rsk:run:drawtest/")
    for k in range(8):
        dg.add_clip(captions[k % 4], 15 * k, 15 * k + 29, 30.0, confidence=0.9)
    data = kdraw.read_quads(dg.store)
    scene = kdraw.build_scene(data, kdraw.read_clips(data), "t")
    kinds = {n.label: n.kind for n in scene.nodes.values()}
    assert kinds["human"] == "manipulator" and kinds["glass_cup"] == "object"
    assert kinds["cold_water"] == "substance" and kinds["Pouring"] == "action"
    merged = {(e.source, e.predicate, e.target): len(e.clips) for e in scene.edges.values()}
    assert merged[("e_human", "grasps", "e_glass_cup")] == 2
    assert merged[("e_cold_water", "pouredInto", "e_centric_bowl")] == 2


def test_cli_draw_without_output_prints_dot(small: Path):
    result = CliRunner().invoke(app, ["draw", str(small), "--at", "2.5", "--no-ontology"])
    assert result.exit_code == 0, result.output
    assert result.output.startswith("digraph rsk {") and "clip 2 · at t = 2.5 s" in result.output
    assert "c_GlassCup" not in result.output and "e_centric_bowl" in result.output


def test_two_runs_keep_their_own_individuals(tmp_path: Path):
    """Merged runs: each run's glass_cup is its own individual, drawn as its own node."""
    both = tmp_path / "both.trig"
    both.write_text(demo_trig(4) + demo_trig(4, base="urn:rsk:run:other/").split("\n", 5)[5])
    data = kdraw.read_quads(both)
    scene = kdraw.build_scene(data, kdraw.read_clips(data), "t", ontology=False)
    cups = sorted(n.id for n in scene.nodes.values() if n.label == "glass_cup")
    assert cups == ["e_glass_cup", "e_glass_cup_2"]
    assert len({n.iri for n in scene.nodes.values() if n.label == "glass_cup"}) == 2


def test_a_broken_bundled_ontology_is_reported_not_drawn_around(tmp_path, monkeypatch):
    """A damaged install (the bundled OWL file cut short) must fail with the file and line, not
    give a drawing whose entities silently lost their kinds (draw once swallowed the error)."""
    from rsk.errors import OntologyLoadError
    from rsk.kb import resources

    broken = tmp_path / "robot_semantics.owl"
    broken.write_text('<?xml version="1.0"?>\n<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">\n<owl:Class')
    monkeypatch.setattr(resources, "ontology_resource", lambda: broken)  # where the install's file is
    demo = Path(__file__).resolve().parents[3] / "examples" / "demo_graph.trig"
    # the ontology index is keyed by the file's path and content: nothing cached stands in for it
    with pytest.raises(OntologyLoadError, match=r"robot_semantics\.owl:\d+"):
        kdraw.draw(demo, fmt="dot")
