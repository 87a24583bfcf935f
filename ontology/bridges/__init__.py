"""Bridge ontologies mapping rsk terms to other ontologies by IRI (no owl:imports)."""
