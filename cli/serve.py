"""`rsk serve`: a read-only SPARQL endpoint over an embedded store."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import command


@command
def serve(
    store: Path = typer.Argument(..., help="Store directory (made by `rsk caption --store DIR` or `rsk merge DIR FILE`)."),
    bind: str = typer.Option("127.0.0.1", help="Address to listen on; one other than loopback needs --public."),
    port: int = typer.Option(7878, min=0, max=65535, help="Port for the SPARQL endpoint (0: any free port)."),
    duration: Optional[float] = typer.Option(
        None, "--duration", min=0, help="Stop after this many seconds (for scripts); default: until Ctrl-C."
    ),
    init: bool = typer.Option(False, "--init", help="Serve a new, empty store where STORE is missing or an empty folder."),
    public: bool = typer.Option(False, "--public", help="Allow a --bind address other than loopback: anyone who reaches it may query."),
    allow_service: bool = typer.Option(False, "--allow-service", help="Pass SERVICE calls to other endpoints through (refused by default)."),
    query_timeout: float = typer.Option(60.0, "--query-timeout", help="Seconds a query may run before the server stops it."),
    max_result_mb: float = typer.Option(256.0, "--max-result-mb", min=0.001, help="An answer is cut (the connection closed) past this many MiB."),
    max_clients: int = typer.Option(8, "--max-clients", min=1, max=1024, help="Queries answered at once; more get HTTP 503."),
) -> None:
    """Serve STORE as a read-only SPARQL 1.1 endpoint at http://BIND:PORT/query.

    `rsk caption --store STORE` may go on writing while it is served: it finds the running server
    through STORE/rsk-serve.json and writes through a private, token-checked port. Each query is
    checked first (size, nesting, SERVICE), held to its Host and Origin, stopped after
    --query-timeout and cut past --max-result-mb. Stop with Ctrl-C or SIGTERM. Example:

        rsk serve run.store --port 7878
    """
    from rsk.errors import StoreError
    from rsk.cli.signals import held_sigterm
    from rsk.kb.graph.serve import Limits, start

    limits = Limits(timeout=query_timeout, max_result_bytes=int(max_result_mb * (1 << 20)), max_clients=max_clients)
    why = None
    with held_sigterm() as held:  # a SIGTERM while it starts stops it once started, note removed
        server = start(store, bind=bind, port=port, init=init, public=public, allow_service=allow_service, limits=limits)
        try:
            held.release()
            if public:
                typer.echo(f"rsk: warning: serving on {bind}, not loopback: anyone who reaches this machine can "
                           "query the store (never write to it)", err=True)
            typer.echo(f"serving {store} read-only at {server.query_url} (Ctrl-C to stop)", err=True)
            if server.wait(duration) is not None:  # the Oxigraph server stopped by itself
                why = server.stopped_because()
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
    if why is not None:
        raise StoreError(f"the Oxigraph server behind the endpoint stopped ({why}); serve the store again")
