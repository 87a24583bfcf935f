"""rsk.kb: the knowledge side of rsk (ontology, command language, dynamic graph, SHACL); no torch here.

    from rsk.kb import resources; resources.ontology_path()
"""
