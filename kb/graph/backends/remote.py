"""The remote store backend: any SPARQL 1.1 Protocol endpoint (Oxigraph server, Virtuoso, Fuseki, ...).

    store = open_store("http://localhost:7878")     # queries to /query, writes to /update

Each write is ONE `INSERT { ... } WHERE {}` request with GRAPH blocks, so a clip is stored whole or
not at all, and the server has committed it when the request returns (both durabilities hold).
Always explicit GRAPH blocks: default-graph semantics differ between servers.
"""
from __future__ import annotations

import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from typing import Sequence

import pyoxigraph as ox

from rsk.errors import GraphLoadError, QueryError, StoreError
from rsk.kb.graph.store import Durability, QueryResult, Store, materialise, trig_body
from rsk.kb.graph.timeindex import ClipSpan
from rsk.kb.rdf import term_value


@dataclass
class Endpoints:
    query: str
    update: str


def endpoints_for(url: str) -> Endpoints:
    """Guess the query and update URLs of a server from the one URL a user gives.

    `http://h:7878` or `.../query` (Oxigraph, Fuseki `/ds/query`): `.../query` + `.../update`;
    `.../sparql` (Virtuoso, GraphDB, QLever, Neptune): the same URL for both.
    """
    u = url.rstrip("/")
    path = urllib.parse.urlsplit(u).path
    if u.endswith("/query"):
        return Endpoints(u, u[: -len("/query")] + "/update")
    if u.endswith("/sparql") or u.endswith("/sparql-auth"):
        return Endpoints(u, u)
    if path in ("", "/") or "/" not in path.strip("/"):
        return Endpoints(u + "/query", u + "/update")
    return Endpoints(u, u)


# URL-encoded form POSTs are the one SPARQL 1.1 Protocol binding every server takes (Virtuoso 7
# does not read a raw application/sparql-query body).
_FORM = "application/x-www-form-urlencoded"


def _form(name: str, text: str) -> bytes:
    return urllib.parse.urlencode({name: text}).encode()


DEFAULT_GRAPH_STANDIN = "urn:rsk:default-graph"


class RemoteStore(Store):
    """A SPARQL 1.1 Protocol endpoint; each write is ONE `INSERT { ... } WHERE {}` request with GRAPH blocks.

    Connection failures, time-outs and 5xx answers are retried `retries` times with exponential
    backoff, then raise StoreError; a rejected request (4xx) fails at once. A write that fails
    leaves the store as it was, and every earlier write stays there.
    """

    def __init__(
        self,
        url: str,
        update_url: str | None = None,
        *,
        timeout: float = 30.0,
        retries: int = 3,
        backoff: float = 0.2,
        read_only: bool = False,
        default_graph: str | None = None,
        headers: dict[str, str] | None = None,
    ):
        ends = endpoints_for(url)
        self.headers = dict(headers or {})  # e.g. the token of a served store's private endpoint
        self.query_url = ends.query
        self.update_url = update_url or ends.update
        self.location = url
        self.timeout = timeout
        self.retries = retries
        self.backoff = backoff
        self.writable = not read_only
        self.default_graph = default_graph

    def _request(self, url: str, data: bytes, content_type: str, accept: str, timeout: float) -> bytes:
        last = ""
        for attempt in range(self.retries + 1):
            req = urllib.request.Request(
                url, data=data, method="POST",
                headers={"Content-Type": content_type, "Accept": accept, "User-Agent": "rsk", **self.headers},
            )
            try:
                with urllib.request.urlopen(req, timeout=timeout) as resp:
                    return resp.read()
            except urllib.error.HTTPError as exc:
                detail = exc.read().decode("utf-8", "replace").strip().splitlines()
                last = f"HTTP {exc.code} {detail[0][:200] if detail else exc.reason}"
                if exc.code < 500:
                    raise QueryError(f"{url}: {last}") from None
            except (urllib.error.URLError, TimeoutError, ConnectionError, OSError) as exc:
                reason = getattr(exc, "reason", exc)
                last = f"{type(reason).__name__}: {reason}" if str(reason) else type(reason).__name__
            if attempt < self.retries:
                time.sleep(self.backoff * (2**attempt))
        raise StoreError(
            f"{url}: no answer after {self.retries + 1} tries ({last}); "
            "is the server running? nothing of this request was written"
        )

    def write(self, body: str, *, clips: Sequence[ClipSpan] | None = None) -> None:
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot write")
        # INSERT { } WHERE { } rather than INSERT DATA: the same one request, and Virtuoso
        # refuses blank nodes (OWL-Time positions, G_e restrictions) inside INSERT DATA.
        try:
            self._request(self.update_url, self._insert(body), _FORM, "*/*", self.timeout)
        except QueryError as exc:
            if self.default_graph is None and "default graph" in str(exc).lower():
                # Virtuoso has no writable default graph; its query default graph is the union
                # of all graphs, so metadata written to a named graph reads the same.
                self.default_graph = DEFAULT_GRAPH_STANDIN
                return self.write(body, clips=clips)
            raise StoreError(f"endpoint refused a write: {exc}") from None
        self._took(clips)

    def _insert(self, body: str) -> bytes:
        if self.default_graph is not None:
            cut = 0 if body.startswith("GRAPH <") else body.find("\nGRAPH <") + 1
            if cut == 0 and not body.startswith("GRAPH <"):
                cut = len(body)
            if cut:
                body = f"GRAPH <{self.default_graph}> {{\n{body[:cut]}}}\n{body[cut:]}"
        return _form("update", "INSERT {\n" + body + "} WHERE {}\n")

    def update(self, sparql: str, timeout: float | None = None) -> None:
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot run an update")
        try:
            self._request(self.update_url, _form("update", sparql), _FORM, "*/*", timeout or self.timeout)
        finally:
            self._index = None
            self.changes += 1

    def load(self, data: bytes | str, fmt: str, batch: int = 20000) -> None:
        """Parsed here, sent in INSERT requests of `batch` quads each."""
        from rsk.kb.rdf import ox_format

        default: list[str] = []
        graphs: dict[str, list[str]] = {}
        n = 0
        try:
            for q in ox.parse(data.encode() if isinstance(data, str) else data, ox_format(fmt)):
                line = f"{q.subject} {q.predicate} {q.object}"
                if isinstance(q.graph_name, ox.DefaultGraph):
                    default.append(line)
                else:
                    graphs.setdefault(q.graph_name.value, []).append(line)
                n += 1
                if n >= batch:
                    self.write(trig_body(default, graphs))
                    default, graphs, n = [], {}, 0
            if n:
                self.write(trig_body(default, graphs))
        except SyntaxError as exc:
            raise StoreError(f"{self.location}: rejected a load: {exc}") from None
        finally:
            self._index = None
            self.changes += 1

    def query(self, sparql: str, timeout: float | None = None) -> QueryResult:
        accept = "application/sparql-results+json, application/n-triples;q=0.9"
        try:
            raw = self._request(self.query_url, _form("query", sparql), _FORM, accept, timeout or self.timeout)
        except StoreError as exc:
            if timeout is not None and "timed out" in str(exc).lower():
                raise QueryError(f"query ran past --timeout {timeout:g} s at {self.location}") from None
            raise GraphLoadError(str(exc)) from None
        text = raw.lstrip()
        try:
            if text.startswith(b"{"):
                result = materialise(ox.parse_query_results(raw, ox.QueryResultsFormat.JSON))
                if result.variables == ["__ASK_RETVAL"]:  # Virtuoso answers ASK as a one-cell table
                    return QueryResult("ask", boolean=bool(result.rows and term_value(result.rows[0][0])))
                return result
            try:
                return materialise(q.triple for q in ox.parse(raw, ox.RdfFormat.N_TRIPLES))
            except SyntaxError:
                return materialise(q.triple for q in ox.parse(raw, ox.RdfFormat.TURTLE))
        except (SyntaxError, ValueError, OSError) as exc:  # a web page, an error page, a truncated answer
            head = text[:60].decode("utf-8", "replace").splitlines()[0] if text else "(empty)"
            why = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
            raise GraphLoadError(f"{self.query_url}: did not answer with SPARQL results ({head!r}...: {why}); "
                                 "is it a SPARQL endpoint?") from None


def open_remote(spec: str, *, read_only: bool = False, durability: Durability | None = None,
                headers: dict[str, str] | None = None) -> RemoteStore:
    """An endpoint; every write is one request the server has committed when it answers, which is
    what either durability asks for. `headers` go with every request (a served store's token)."""
    return RemoteStore(spec, read_only=read_only, headers=headers)
