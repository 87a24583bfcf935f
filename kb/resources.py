"""The one place that finds bundled data: the ontology, its bridges, the SHACL shapes, the step statistics.

    with ontology_file() as path: ...   # a real path, for HermiT
"""
from __future__ import annotations

import contextlib
from importlib.resources import as_file, files
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Iterator

ONTOLOGY_IRI = "https://w3id.org/rsk/onto"  # the ontology document, which resolves offline to the bundled file
ONTOLOGY_NAME = "robot_semantics.owl"


def __getattr__(name: str):
    """`ONTOLOGY_NS`, the `rs:` namespace, from the checked DefinedNamespace in kb/ontology/terms.py
    (looked up on first use, so that a cached `rsk reason` never imports rdflib)."""
    if name == "ONTOLOGY_NS":
        from rsk.kb.ontology.terms import RS

        return str(RS._NS)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def ontology_resource() -> Traversable:
    return files("rsk.ontology") / ONTOLOGY_NAME


def bridge_resource(name: str = "soma") -> Traversable:
    return files("rsk.ontology.bridges") / f"{name}.owl"


def shapes_resources() -> list[Traversable]:
    return sorted(
        (r for r in files("rsk.shapes").iterdir() if r.name.endswith(".ttl")), key=lambda r: r.name
    )


def transitions_resource() -> Traversable:
    """The step transition table learned from training annotations (tools/learn_transitions.py)."""
    return files("rsk.kb.episodes") / "transitions.json"


@contextlib.contextmanager
def ontology_file() -> Iterator[Path]:
    """The bundled ontology as a real file path (a temporary copy inside a zip install)."""
    with as_file(ontology_resource()) as path:
        yield Path(path)


@contextlib.contextmanager
def bridge_file(name: str = "soma") -> Iterator[Path]:
    with as_file(bridge_resource(name)) as path:
        yield Path(path)


# IRIs that resolve offline to bundled files, as pySHACL bakes in well-known IRIs.
def offline_location(iri: str) -> Traversable | None:
    iri = iri.rstrip("#/")
    if iri == ONTOLOGY_IRI or iri.startswith(ONTOLOGY_IRI + "/") and iri.endswith(".owl"):
        return ontology_resource()
    return None
