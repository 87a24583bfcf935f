"""The bundled SHACL shapes (Turtle), found through rsk.kb.resources."""
