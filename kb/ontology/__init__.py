"""The ontology side: its terms, the commonsense graph G_e of an entity, HermiT, lint, counts,
linking words to terms and the command language.

    from rsk.kb.ontology.command import parse; parse("wam grasp glass_cup").action.term
"""
