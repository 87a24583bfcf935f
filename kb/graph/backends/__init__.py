"""The store backends, one file each, all implementing `rsk.kb.graph.store.Store`:
`memory` (Oxigraph in memory, and saved files), `embedded` (a store directory on disk) and
`remote` (a SPARQL 1.1 endpoint). Open them through `rsk.kb.graph.store.open_store`.

    from rsk.kb.graph.store import open_store; open_store("http://localhost:7878")
"""
