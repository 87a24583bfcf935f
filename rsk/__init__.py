"""rsk, the Robot Semantics Kit: ontology, captioner and dynamic knowledge graph.

    >>> import rsk; rsk.__version__
"""
__version__ = "0.1.0"
