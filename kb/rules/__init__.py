"""Rules a dynamic graph must satisfy: the SHACL shapes, loaded and run per clip or on a whole graph.

    from rsk.kb.rules.shacl import validate
"""
