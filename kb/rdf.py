"""RDF plumbing every part of kb shares: namespaces, the one pyoxigraph <-> rdflib term converter
and format names, the one local-name helper, and the N-Triples writers of the hot path.

    from rsk.kb.rdf import RS_NS, local_name, to_rdflib; local_name(RS.GlassCup)   # 'GlassCup'

The library speaks rdflib terms at its boundary (query rows, quads, graphs); pyoxigraph terms stay
inside the store backends and the engines that run on Oxigraph, and cross over only through
`to_rdflib` / `to_oxigraph`. The `rs:` namespace comes from the checked DefinedNamespace in
`kb/ontology/terms.py`; this module only spells it as a plain string for fast text building.
"""
from __future__ import annotations

import math
import re
from typing import Any

from rdflib import BNode, Literal, URIRef

from rsk.errors import UsageError
from rsk.kb.ontology.names import local_name  # noqa: F401 - the one local-name helper, stdlib only
from rsk.kb.ontology.terms import RS

RS_NS = str(RS._NS)  # the rs: namespace, as a plain string
RDF_NS = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
RDFS_NS = "http://www.w3.org/2000/01/rdf-schema#"
OWL_NS = "http://www.w3.org/2002/07/owl#"
XSD_NS = "http://www.w3.org/2001/XMLSchema#"
TIME_NS = "http://www.w3.org/2006/time#"
PROV_NS = "http://www.w3.org/ns/prov#"
SKOS_NS = "http://www.w3.org/2004/02/skos/core#"

# The prefixes rsk writes in Turtle/TriG and shows in tables.
PREFIXES = {
    "rs": RS_NS,
    "rdf": RDF_NS,
    "rdfs": RDFS_NS,
    "owl": OWL_NS,
    "xsd": XSD_NS,
    "time": TIME_NS,
    "prov": PROV_NS,
    "skos": SKOS_NS,
}

_XSD_STRING = XSD_NS + "string"


def curie(iri: Any, prefixes: dict[str, str] = PREFIXES) -> str | None:
    """`rs:GlassCup` for an IRI under one of `prefixes`, else None."""
    text = str(iri)
    for prefix, ns in prefixes.items():
        if text.startswith(ns) and len(text) > len(ns):
            return f"{prefix}:{text[len(ns):]}"
    return None


# --- the one converter between pyoxigraph and rdflib terms -----------------------------------------

_CACHE: dict = {}
_CACHE_MAX = 500_000


def to_rdflib(term: Any) -> Any:
    """A pyoxigraph term (NamedNode, BlankNode, Literal, DefaultGraph) as an rdflib term
    (URIRef, BNode, Literal; None for the default graph). None stays None."""
    if term is None:
        return None
    hit = _CACHE.get(term)
    if hit is not None:
        return hit
    import pyoxigraph as ox

    if isinstance(term, ox.NamedNode):
        out: Any = URIRef(term.value)
    elif isinstance(term, ox.BlankNode):
        out = BNode(term.value)
    elif isinstance(term, ox.Literal):
        if term.language:
            out = Literal(term.value, lang=term.language)
        elif term.datatype.value == _XSD_STRING:
            out = Literal(term.value)
        else:
            out = Literal(term.value, datatype=URIRef(term.datatype.value))
    elif isinstance(term, ox.DefaultGraph):
        return None
    else:
        raise TypeError(f"not a pyoxigraph term: {term!r}")
    if len(_CACHE) < _CACHE_MAX:
        _CACHE[term] = out
    return out


_OX_FORMATS = {"turtle": "TURTLE", "ttl": "TURTLE", "trig": "TRIG", "nquads": "N_QUADS", "nq": "N_QUADS",
               "nt": "N_TRIPLES", "json-ld": "JSON_LD", "xml": "RDF_XML"}


def ox_format(fmt: str) -> Any:
    """An rdflib format name (ttl, trig, nquads, nt, json-ld, xml) as a pyoxigraph RdfFormat."""
    import pyoxigraph as ox

    try:
        return getattr(ox.RdfFormat, _OX_FORMATS[fmt])
    except KeyError:
        raise UsageError(f"unknown RDF format {fmt!r} (use {', '.join(_OX_FORMATS)})") from None


def to_oxigraph(term: Any) -> Any:
    """An rdflib term as a pyoxigraph term (None -> the default graph)."""
    import pyoxigraph as ox

    if term is None:
        return ox.DefaultGraph()
    if isinstance(term, URIRef):
        return ox.NamedNode(str(term))
    if isinstance(term, BNode):
        return ox.BlankNode(str(term))
    if isinstance(term, Literal):
        if term.language:
            return ox.Literal(str(term), language=term.language)
        if term.datatype is not None:
            return ox.Literal(str(term), datatype=ox.NamedNode(str(term.datatype)))
        return ox.Literal(str(term))
    raise TypeError(f"not an rdflib term: {term!r}")


def term_value(term: Any) -> Any:
    """A term as a Python value: IRIs and strings as str, numbers as int/float, booleans as bool,
    None as None (a malformed number stays its lexical form)."""
    if term is None:
        return None
    if isinstance(term, Literal):
        value = term.toPython()
        if isinstance(value, (int, float, bool, str)):
            return value
        return str(term)
    return str(term)


# --- N-Triples text: the hot path builds text, never rdflib or pyoxigraph objects ------------------

_ESCAPE = re.compile(r'[\\"\n\r\t\x00-\x1f]')
_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape_char(m: re.Match) -> str:
    ch = m.group(0)
    return _ESCAPES.get(ch) or f"\\u{ord(ch):04X}"


def nt_string(text: str) -> str:
    """A plain xsd:string literal in N-Triples syntax."""
    return '"' + _ESCAPE.sub(_escape_char, text) + '"'


_DOUBLE = f'"^^<{XSD_NS}double>'


def nt_double(value: float) -> str:
    value = float(value)
    if math.isfinite(value):  # the hot path
        return f'"{value!r}{_DOUBLE}'
    lex = "NaN" if value != value else "INF" if value > 0 else "-INF"
    return f'"{lex}{_DOUBLE}'


def nt_term(term: Any) -> str:
    """An rdflib (or pyoxigraph) term in N-Triples syntax."""
    if isinstance(term, URIRef):
        return f"<{term}>"
    if isinstance(term, BNode):
        return f"_:{term}"
    if isinstance(term, Literal):
        if term.language:
            return f"{nt_string(str(term))}@{term.language}"
        if term.datatype is not None and str(term.datatype) != _XSD_STRING:
            return f"{nt_string(str(term))}^^<{term.datatype}>"
        return nt_string(str(term))
    import pyoxigraph as ox

    if isinstance(term, (ox.NamedNode, ox.BlankNode, ox.Literal)):
        return str(term)
    raise TypeError(f"not an RDF term: {term!r}")
