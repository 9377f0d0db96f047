"""``occpos config show``: the effective configuration with units and help."""

from __future__ import annotations

from pathlib import Path

import typer

config_app = typer.Typer(help="The configuration file: one schema, defaults, units.", no_args_is_help=True)


@config_app.command("show")
def show(
    config: Path = typer.Option(None, "--config", "-c", help="YAML config file to merge over the defaults."),
) -> None:
    """Print the effective configuration (YAML, a comment with unit and meaning per parameter)."""
    from occpos.config import format_config, load_config

    typer.echo(format_config(load_config(config)), nl=False)


def register(app: typer.Typer) -> None:
    app.add_typer(config_app, name="config")
