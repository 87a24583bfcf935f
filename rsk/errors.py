"""The one error hierarchy of rsk; the CLI turns these into `rsk: error: ...` and an exit code.

    raise OntologyLoadError(f"{path}:{line}: not well-formed RDF/XML (fix the file or re-export it)")

Exit codes (documented in README.md and every `--help`):
    0 ok / consistent / conforms, 1 problems found, 2 usage error, 3 input could not be loaded.
"""
from __future__ import annotations

EXIT_OK = 0
EXIT_PROBLEMS = 1
EXIT_USAGE = 2
EXIT_LOAD = 3


class RskError(Exception):
    """Base of every error rsk reports to a user; the message is one line, saying what to do."""

    exit_code: int = EXIT_LOAD


class UsageError(RskError):
    """Arguments that cannot work together, or a value out of range."""

    exit_code = EXIT_USAGE


class OntologyLoadError(RskError):
    """An ontology file is missing, malformed, or imports something unreachable offline."""


class ShapesError(RskError):
    """A SHACL shapes file is missing or malformed."""


class ReasonerError(RskError):
    """HermiT could not run: Java missing, a crash, or a time-out."""


class QueryError(RskError):
    """A SPARQL query is malformed, refused (update, SERVICE) or ran past its time-out."""

    exit_code = EXIT_USAGE


class GraphLoadError(RskError):
    """A saved graph, a store directory or an endpoint could not be read."""


class StoreError(RskError):
    """A store could not be written: locked, not a store, or an endpoint that refuses."""


class ParseError(RskError):
    """A command-language sentence does not parse; names the word and its position."""

    exit_code = EXIT_PROBLEMS


class UnknownEntityError(RskError):
    """A word or IRI that no term of the ontology matches (exact or close); a result, exit 1."""

    exit_code = EXIT_PROBLEMS


class VideoError(RskError):
    """A video, camera, bag or frame folder could not be opened or decoded."""


class DatasetError(RskError):
    """A dataset record is malformed; names the file and line."""


class CheckpointError(RskError):
    """A checkpoint file is missing, of the wrong kind, or does not match the model."""


class RenderError(RskError):
    """A picture could not be made: Graphviz missing, failing or too slow."""


class RskNote(UserWarning):
    """Not an error: something the library found that a user should hear of (a store that set a
    corrupt clip-log record aside, an output kept from an interrupted run). Raised with
    `warnings.warn(RskNote(...))`; the CLI prints it as `rsk: note: ...` on stderr."""
