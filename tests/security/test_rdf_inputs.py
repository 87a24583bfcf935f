"""Untrusted RDF files (issue 18, cases 6-8): bounded entities, nesting and size; nothing fetched,
no local file read that the input names unless `rsk --allow-imports DIR` allows it.

Each hostile input runs in a child with at most 10 s of CPU and 1 GiB of memory (tests/_proc.py).
"""
from __future__ import annotations

import base64
import json
import re

import pytest

from rsk.kb.safe_parse import check_file
from tests._proc import run_rsk, within_limits
from tests.conftest import ROOT
from tests.security.test_serve import Trap

DEMO = ROOT / "examples" / "demo_graph.trig"
RDF_HEAD = ('<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
            'xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#" xmlns:owl="http://www.w3.org/2002/07/owl#">\n')


def quadratic_blowup(path):
    """~300 KB: one 30 KB entity referenced 10,000 times (300 MB once expanded, more in a parser)."""
    body = "".join(f'<rdf:Description rdf:about="urn:x{i}"><rdfs:label>&big;&big;&big;</rdfs:label></rdf:Description>\n'
                   for i in range(3300))
    path.write_text('<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [<!ENTITY big "' + "A" * 30000 + '">]>\n'
                    + RDF_HEAD + body + "</rdf:RDF>\n")
    return path


def billion_laughs(path):
    """~1.2 KB: ten levels of ten references, 10^9 'lol's expanded."""
    entities = ['<!ENTITY lol0 "lol">'] + [f'<!ENTITY lol{i} "{("&lol%d;" % (i - 1)) * 10}">' for i in range(1, 10)]
    path.write_text('<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n' + "\n".join(entities) + "\n]>\n" + RDF_HEAD
                    + '<owl:Class rdf:about="urn:c"><rdfs:label>&lol9;</rdfs:label></owl:Class>\n</rdf:RDF>\n')
    return path


def laughs_in_attributes(path):
    """The same expansion hidden in attribute values, which every XML parser expands."""
    entities = ['<!ENTITY a "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa">']
    entities += [f'<!ENTITY {c} "{("&%s;" % p) * 16}">' for p, c in zip("abcde", "bcdef")]
    path.write_text('<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [' + "".join(entities) + "]>\n" + RDF_HEAD
                    + "".join(f'<rdf:Description rdf:about="urn:&f;{i}"/>\n' for i in range(50)) + "</rdf:RDF>\n")
    return path


def deep_xml(path, depth=20000):
    """Nesting Oxigraph's RDF/XML parser takes quadratic time over (9 s at 20,000 levels)."""
    path.write_text('<?xml version="1.0"?>\n' + RDF_HEAD + "<rdf:Description><rdfs:seeAlso>" * depth
                    + "</rdfs:seeAlso></rdf:Description>" * depth + "</rdf:RDF>\n")
    return path


def external_entity(path, target):
    path.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [<!ENTITY xxe SYSTEM "file://{target}">]>\n'
                    + RDF_HEAD + '<owl:Class rdf:about="urn:c"><rdfs:label>&xxe;</rdfs:label></owl:Class>\n</rdf:RDF>\n')
    return path


HOSTILE = {"quadratic": quadratic_blowup, "laughs": billion_laughs, "attributes": laughs_in_attributes,
           "deep": deep_xml}


@pytest.fixture(params=sorted(HOSTILE))
def hostile(request, tmp_path):
    return HOSTILE[request.param](tmp_path / f"{request.param}.rdf")


@pytest.mark.parametrize("argv", [
    ["sparql", "{f}", "ASK {{ ?s ?p ?o }}"],
    ["info", "{f}"],
    ["validate", "{f}"],
    ["merge", "{f}", "-o", "{tmp}/out.trig"],
    ["draw", "{f}", "-o", "{tmp}/g.dot"],
    ["view", "{f}", "-o", "{tmp}/v.html"],
    # ways in the merged branches added (issue 18 audit): the steps, the questions, the clip state
    ["episodes", "{f}"],
    ["ask", "{f}", "what did the wam pour into the glass_cup?"],
    ["validate", "{f}", "--state", "derive", "--layer", "steps"],
], ids=lambda a: " ".join(a[:1] + [x for x in a if x.startswith("--")]))
def test_a_hostile_graph_file_is_refused_within_limits(hostile, tmp_path, argv):
    """Case 6: `sparql info validate merge draw view` grew to 5-10 GB on the quadratic file."""
    run = run_rsk(*[a.format(f=hostile, tmp=tmp_path) for a in argv])
    assert run.code == 3, (run.code, run.err[-400:])
    assert run.one_line, run.err[-400:]
    assert within_limits(run), (run.cpu, run.peak)
    assert not (tmp_path / "out.trig").exists()


@pytest.mark.parametrize("argv", [
    ["stats", "--ontology", "{f}"],
    ["report", "--ontology", "{f}"],
    ["query", "cup", "--ontology", "{f}"],
    ["parse", "wam grasp cup", "--ontology", "{f}"],
    ["validate", str(DEMO), "--ontology", "{f}"],
    ["validate", str(DEMO), "--shapes", "{f}"],
    ["reason", "--ontology", "{f}", "--no-cache"],
], ids=lambda a: " ".join(a[:1] + [x for x in a if x.startswith("--")]))
def test_a_hostile_ontology_or_shapes_file_is_refused_within_limits(hostile, argv):
    """Case 7: the 1.2 KB billion-laughs file hung these at 100 % CPU for 15 minutes and more."""
    run = run_rsk(*[a.format(f=hostile) for a in argv])
    assert run.code == 3, (run.code, run.err[-400:])
    assert run.one_line, run.err[-400:]
    assert within_limits(run), (run.cpu, run.peak)


def test_external_entities_are_never_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET")
    xxe = external_entity(tmp_path / "xxe.rdf", secret)
    for argv in (["sparql", xxe, "SELECT ?l WHERE { ?s ?p ?l }"], ["stats", "--ontology", xxe]):
        run = run_rsk(*argv)
        assert run.code == 3 and run.one_line and "external entity" in run.err
        assert "TOP-SECRET" not in run.out + run.err


def test_protege_style_entities_still_load(tmp_path):
    """Internal entities as Protégé writes them are fine: they expand to a few bytes each."""
    onto = tmp_path / "protege.owl"
    onto.write_text('<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n<!ENTITY owl "http://www.w3.org/2002/07/owl#" >\n'
                    '<!ENTITY ex "urn:ex#" >\n]>\n' + RDF_HEAD
                    + "".join(f'<owl:Class rdf:about="&ex;C{i}"><rdfs:subClassOf rdf:resource="&owl;Thing"/></owl:Class>\n'
                              for i in range(500)) + "</rdf:RDF>\n")
    run = run_rsk("sparql", onto, "SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }", "--emit", "csv")
    assert run.code == 0 and run.out.split()[-1] == "1000", run.err
    run = run_rsk("stats", "--ontology", onto)
    assert run.code == 0 and "classes: 500" in run.out, run.err


def test_byte_and_triple_budgets(tmp_path):
    big = tmp_path / "big.nt"
    big.write_text("".join(f"<urn:s{i}> <urn:p> <urn:o{i}> .\n" for i in range(5000)))
    run = run_rsk("info", big, env={"RSK_MAX_INPUT_BYTES": "10000"})
    assert run.code == 3 and run.one_line and "over the input limit" in run.err
    run = run_rsk("info", big, env={"RSK_MAX_TRIPLES": "1000"})
    assert run.code == 3 and run.one_line and "triple budget" in run.err
    run = run_rsk("stats", "--ontology", big, env={"RSK_MAX_TRIPLES": "1000"})
    assert run.code == 3 and run.one_line and "triple budget" in run.err
    run = run_rsk("info", big)
    assert run.code == 0, run.err


# --- case 8: what an input names is not fetched or read -------------------------------------------

def test_a_remote_json_ld_context_is_never_fetched(tmp_path):
    trap = Trap()
    try:
        doc = tmp_path / "remote.jsonld"
        doc.write_text(json.dumps({"@context": trap.url + "/context.jsonld", "@id": "urn:a", "name": "x"}))
        for argv in (["stats", "--ontology", doc], ["sparql", doc, "ASK { ?s ?p ?o }"], ["info", doc],
                     ["episodes", doc], ["ask", doc, "what did the wam grasp?"]):
            run = run_rsk(*argv)
            assert trap.hits == [], argv
            assert run.code == 3 and run.one_line and "never fetches" in run.err, run.err
    finally:
        trap.close()


def test_a_local_json_ld_context_needs_allow_imports(tmp_path):
    (tmp_path / "ctx").mkdir()
    context = tmp_path / "ctx" / "context.jsonld"
    context.write_text(json.dumps({"@context": {"name": "urn:v#name"}}))
    for ref in (context.as_uri(), "ctx/context.jsonld"):
        doc = tmp_path / "doc.jsonld"
        doc.write_text(json.dumps({"@context": ref, "@id": "urn:a", "name": "x"}))
        run = run_rsk("stats", "--ontology", doc)  # rdflib would read the local file it names
        assert run.code == 3 and run.one_line and "--allow-imports" in run.err, run.err
        run = run_rsk("sparql", doc, "SELECT ?n WHERE { ?s <urn:v#name> ?n }", "--emit", "csv")
        assert run.code == 3 and run.one_line and "--allow-imports" in run.err
        run = run_rsk("--allow-imports", tmp_path / "ctx", "sparql", doc, "SELECT ?n WHERE { ?s <urn:v#name> ?n }",
                      "--emit", "csv")
        assert run.code == 0 and run.out.split()[-1] == "x", run.err
    # a folder that does not hold the context does not allow it
    (tmp_path / "other").mkdir()
    run = run_rsk("--allow-imports", tmp_path / "other", "stats", "--ontology", doc)
    assert run.code == 3 and "--allow-imports" in run.err


def test_owl_imports_of_a_local_file_needs_allow_imports(tmp_path):
    secret = tmp_path / "private" / "notes.owl"
    secret.parent.mkdir()
    secret.write_text('<?xml version="1.0"?>\n' + RDF_HEAD + '<owl:Ontology rdf:about="urn:notes"/></rdf:RDF>\n')
    onto = tmp_path / "main.owl"
    for ref in (secret.as_uri(), "private/notes.owl"):
        onto.write_text('<?xml version="1.0"?>\n' + RDF_HEAD + f'<owl:Ontology rdf:about="urn:main"><owl:imports '
                        f'rdf:resource="{ref}"/></owl:Ontology>\n<owl:Class rdf:about="urn:main#C"/>\n</rdf:RDF>\n')
        run = run_rsk("reason", "--ontology", onto, "--no-cache", cpu=60)
        assert run.code == 3 and run.one_line and "reads a local file" in run.err, run.err
    run = run_rsk("--allow-imports", secret.parent, "reason", "--ontology", onto, "--no-cache", cpu=60,
                  memory=4 << 30)
    assert "reads a local file" not in run.err


PNG = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==")


def test_view_embeds_only_images_under_the_graph_folder_or_assets(tmp_path):
    outside = tmp_path / "elsewhere" / "private.png"
    outside.parent.mkdir()
    outside.write_bytes(PNG)
    beside = tmp_path / "run" / "att.png"
    beside.parent.mkdir()
    beside.write_bytes(PNG)
    text = DEMO.read_text()
    clips = sorted(set(re.findall(r"<(urn:rsk:run:demo-wam/clip/\d+)>", text)))
    extra = (f"<{clips[0]}> <https://w3id.org/rsk/onto#attentionFile> \"{outside}\" .\n"
             f"<{clips[1]}> <https://w3id.org/rsk/onto#attentionFile> \"att.png\" .\n")
    graph = tmp_path / "run" / "graph.trig"
    graph.write_text(text + "\n" + extra)
    run = run_rsk("view", graph, "-o", tmp_path / "page.html", cpu=60, memory=4 << 30)
    assert run.code == 0, run.err
    page = (tmp_path / "page.html").read_text()
    assert page.count("data:image/png;base64,") == 1  # the image beside the graph, not the other
    run = run_rsk("view", graph, "-o", tmp_path / "page2.html", "--assets", outside.parent, cpu=60, memory=4 << 30)
    assert run.code == 0, run.err
    assert (tmp_path / "page2.html").read_text().count("data:image/png;base64,") == 2


def test_check_file_passes_the_bundled_ontology_and_examples():
    from rsk.kb.resources import ontology_file

    with ontology_file() as bundled:
        assert check_file(bundled) is None
    for example in (ROOT / "examples").glob("*.trig"):
        assert check_file(example) is None
