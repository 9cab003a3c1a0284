"""The graph core: node declarations (spec, conditions, values), the texgraph/1 format (graph,
jsondata, schema), evaluation (engine, context, cache, diagnostics), channels and errors.

Nothing here imports the node implementations' kernels, the renderer, the CLI or the server;
``graph`` imports ``texgraph.nodes`` only to register the built-in node types.
"""
