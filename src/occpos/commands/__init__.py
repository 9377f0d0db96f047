"""CLI commands, one module per pipeline stage; each exposes ``register(app)``.

Import only typer (and the standard library) at module level: heavy modules are imported inside commands.
"""
