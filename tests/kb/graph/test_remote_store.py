"""The remote store against real servers on 127.0.0.1: Oxigraph (from the `oxigraph` PyPI
package) and, where Debian's virtuoso-opensource is installed, Virtuoso."""
from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from rsk.errors import StoreError
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.backends.remote import RemoteStore
from rsk.kb.graph.sources import merge, sparql
from rsk.kb.graph.store import open_store


def read_store(spec):
    return open_store(spec, read_only=True)


RS = "https://w3id.org/rsk/onto#"
OXIGRAPH = Path(sys.executable).with_name("oxigraph")
TYPES = f"SELECT DISTINCT ?t WHERE {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }} ORDER BY ?t"
STREAM = ["wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl", "wam release glass_cup"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(url: str, proc: subprocess.Popen, seconds: float = 20) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}")
        try:
            urllib.request.urlopen(url, timeout=1).close()
            return
        except Exception:
            time.sleep(0.1)
    raise RuntimeError(f"{url} did not come up")


class Oxigraph:
    def __init__(self, location: Path):
        self.location, self.port, self.proc = location, free_port(), None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self):
        self.proc = subprocess.Popen(
            [str(OXIGRAPH), "serve", "--location", str(self.location), "--bind", f"127.0.0.1:{self.port}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for(self.url + "/query?query=ASK%7B%7D", self.proc)
        return self

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)


@pytest.fixture
def oxigraph(tmp_path):
    if not OXIGRAPH.exists():
        pytest.skip(f"{OXIGRAPH} missing (pip install oxigraph)")
    server = Oxigraph(tmp_path / "served").start()
    yield server
    server.stop()


@pytest.mark.slow
@pytest.mark.server
def test_write_and_query_over_http(oxigraph):
    dg = DynamicGraph(oxigraph.url, base="urn:rsk:run:http/")
    for k, text in enumerate(STREAM):
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0, confidence=0.9)
    source = read_store(oxigraph.url)
    assert [r[0].rsplit("#")[-1] for r in sparql(source, TYPES).values()] == ["Grasping", "Pouring", "Releasing"]
    assert [r[0].rsplit("#")[-1] for r in sparql(source, TYPES, at=1.2).values()] == ["Pouring", "Releasing"]
    assert [e.index for e in DynamicGraph(source).events()] == [0, 1, 2]
    # G_e landed in its own graph
    assert sparql(source, "ASK { GRAPH <urn:rsk:run:http/ontology> { ?s ?p ?o } }").boolean


@pytest.mark.server
def test_server_going_away_loses_nothing(oxigraph, tmp_path):
    dg = DynamicGraph(RemoteStore(oxigraph.url, retries=1, backoff=0.05, timeout=2), base="urn:rsk:run:down/")
    for k in range(3):
        dg.add_clip(STREAM[k], 15 * k, 15 * k + 29, 30.0)
    oxigraph.stop()
    with pytest.raises(StoreError, match="after 2 tries"):
        dg.add_clip("none", 45, 74, 30.0)
    oxigraph.start()  # same on-disk location
    assert dg.add_clip("none", 45, 74, 30.0).endswith("clip/3")  # the failed clip's number is reused
    ks = read_store(oxigraph.url).query(f"SELECT ?k WHERE {{ ?c <{RS}clipIndex> ?k }} ORDER BY ?k").values()
    assert [k for (k,) in ks] == [0, 1, 2, 3]


@pytest.mark.server
def test_merge_from_endpoint_to_file(oxigraph, tmp_path):
    dg = DynamicGraph(oxigraph.url)
    dg.add_clip("wam grasp glass_cup", 0, 29, 30.0)
    other = tmp_path / "other.trig"
    from rsk.kb.graph.sources import serialize

    second = DynamicGraph(None)
    second.add_clip("none", 0, 29, 30.0)
    other.write_bytes(serialize(second.store, "trig"))
    report, data = merge(tmp_path / "all.nq", [oxigraph.url, other])
    assert report.runs == 2 and report.clips == 2 and data


VIRTUOSO = shutil.which("virtuoso-t")
ISQL = shutil.which("isql-vt") or shutil.which("isql")
VIRTUOSO_INI = """[Database]
DatabaseFile = {d}/virtuoso.db
ErrorLogFile = {d}/virtuoso.log
LockFile = {d}/virtuoso.lck
TransactionFile = {d}/virtuoso.trx
xa_persistent_file = {d}/virtuoso.pxa
[Parameters]
ServerPort = {isql}
DirsAllowed = ., {d}
NumberOfBuffers = 10000
MaxDirtyBuffers = 6000
[HTTPServer]
ServerPort = {http}
ServerRoot = {d}
[SPARQL]
ResultSetMaxRows = 100000
MaxQueryExecutionTime = 60
"""


@pytest.fixture
def virtuoso(tmp_path):
    if VIRTUOSO is None or ISQL is None:
        pytest.skip("virtuoso-t not installed (Debian: apt-get install virtuoso-opensource)")
    d = tmp_path / "virtuoso"
    d.mkdir()
    isql_port, http_port = free_port(), free_port()
    (d / "virtuoso.ini").write_text(VIRTUOSO_INI.format(d=d, isql=isql_port, http=http_port))
    proc = subprocess.Popen([VIRTUOSO, "+foreground", "+configfile", str(d / "virtuoso.ini")],
                            cwd=d, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(f"http://127.0.0.1:{http_port}/sparql?query=ASK%7B%7D", proc, 60)
        subprocess.run([ISQL, str(isql_port), "dba", "dba",
                        "exec=grant SPARQL_UPDATE to \"SPARQL\";"], check=True, capture_output=True, timeout=30)
        yield f"http://127.0.0.1:{http_port}/sparql"
    finally:
        proc.terminate()
        proc.wait(30)


@pytest.mark.slow
@pytest.mark.server
@pytest.mark.virtuoso
def test_virtuoso_write_and_query(virtuoso):
    dg = DynamicGraph(virtuoso, base="urn:rsk:run:virtuoso/")
    for k, text in enumerate(STREAM):
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0, confidence=0.9)
    source = read_store(virtuoso)
    got = sparql(source, f"""SELECT DISTINCT ?t WHERE {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }}
        FILTER(STRSTARTS(STR(?g), "urn:rsk:run:virtuoso/")) }} ORDER BY ?t""", at=1.2)
    assert [r[0].rsplit("#")[-1] for r in got.values()] == ["Pouring", "Releasing"]
