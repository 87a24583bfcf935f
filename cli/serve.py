"""`rsk serve`: a read-only SPARQL endpoint over an embedded store."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import command


@command
def serve(
    store: Path = typer.Argument(..., help="Store directory (made by `rsk caption --store DIR`; created if missing)."),
    bind: str = typer.Option("127.0.0.1", help="Address to listen on; loopback unless you mean otherwise."),
    port: int = typer.Option(7878, help="Port for the SPARQL endpoint (0: any free port)."),
    duration: Optional[float] = typer.Option(
        None, "--duration", min=0, help="Stop after this many seconds (for scripts); default: until Ctrl-C."
    ),
) -> None:
    """Serve STORE as a read-only SPARQL 1.1 endpoint at http://BIND:PORT/query.

    `rsk caption --store STORE` may go on writing while it is served: it finds the running server
    and writes through it. Stop with Ctrl-C. Example:

        rsk serve run.store --port 7878
    """
    from rsk.kb.graph.serve import start

    server = start(store, bind=bind, port=port)
    typer.echo(f"serving {store} read-only at {server.query_url} (Ctrl-C to stop)", err=True)
    try:
        server.wait(duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()

