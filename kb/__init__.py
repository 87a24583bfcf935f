"""rsk.kb: the knowledge side of rsk; no torch here.

    from rsk.kb.graph.store import open_store; open_store("examples/demo_graph.trig").index.span

- `rsk.kb.ontology`: terms, the ontology knowledge G_e, HermiT, lint and counts, linking, the command language
- `rsk.kb.graph`: the dynamic graph of clips and its recorder, the time index and Allen relations, the
  store protocol (`store`) and its backends (`backends`), sources (query, merge, info), the endpoint
- `rsk.kb.rules`: SHACL shapes loading and validation
- `rsk.kb.views`: pictures and the HTML viewer
- `rsk.kb.evaluation`: captions of real clips judged against hand labels through the ontology
- `rsk.kb.episodes`: clips smoothed into steps and tasks, and questions over them
- `rsk.kb.rdf`: namespaces, the pyoxigraph <-> rdflib term converter, the local-name helper
- `rsk.kb.resources`: the one place that finds bundled files
"""
