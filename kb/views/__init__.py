"""Pictures of graphs: Graphviz drawings of clips and entities, and the self-contained HTML viewer.

    from rsk.kb.views.draw import draw
"""
