"""Names of terms: the local name of an IRI, and the word forms the linker compares.

    local_name(RS.GlassCup)   # 'GlassCup' (RS: rsk.kb.ontology.terms)

Standard library only, so the cached `rsk reason` path can use it without importing rdflib.
`local_name` is what the shapes' `REPLACE(STR(?x), "^.*[/#]", "")` gives, for every IRI that has
a `/` or a `#`; a URN without either gives its last `:` segment.
"""
from __future__ import annotations

import re

_CAMEL = re.compile(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])")
_SEPARATORS = re.compile(r"[\s_\-]+")


def local_name(iri) -> str:
    """`http://example.org/onto#GlassCup` -> `GlassCup`, `urn:rsk:run:t/entity/wam` -> `wam`,
    `urn:x:S` -> `S`; an IRI ending in a separator keeps its last segment (`.../onto#` -> `onto`)."""
    text = str(iri)
    trimmed = text.rstrip("#/")
    for separators in ("#/", ":"):
        cut = max(trimmed.rfind(s) for s in separators)
        if cut >= 0:
            return trimmed[cut + 1:] or text
    return text


def normalise(text: str) -> str:
    """`Centric_Mug`, `centric mug`, `centric-mug` -> `centric mug`; CamelCase is NOT split here."""
    return _SEPARATORS.sub(" ", text.strip()).lower()


def split_name(name: str) -> str:
    """A local name as words: `CentricMug` -> `centric mug`, `WAMArm` -> `wam arm`."""
    return normalise(_CAMEL.sub(" ", name))
