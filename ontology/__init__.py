"""The bundled robot_semantics ontology (RDF/XML), found through rsk.kb.resources."""
