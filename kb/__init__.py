"""rsk.kb: the knowledge side of rsk; no torch here.

    from rsk.kb import resources; resources.ontology_file()

- `rsk.kb.ontology`: terms, the ontology knowledge G_e, HermiT, lint and counts, linking, the command language
- `rsk.kb.graph`: the clip model and dynamic graph, time index and Allen relations, stores, sources, the endpoint
- `rsk.kb.rules`: SHACL shapes loading and validation
- `rsk.kb.views`: pictures and the HTML viewer
- `rsk.kb.evaluation`: captions of real clips judged against hand labels through the ontology
- `rsk.kb.resources`: the one place that finds bundled files
"""
