"""The dynamic knowledge graph: clips as named graphs, their time index and Allen relations, the
stores that hold them, the sources that open saved graphs, and the served endpoint.

    from rsk.kb.graph.dynamic_graph import DynamicGraph
"""
