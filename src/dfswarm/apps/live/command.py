"""The ``dfswarm serve`` command (registered in :mod:`dfswarm.apps.cli`)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..common import handled


@click.command()
@click.argument("scenario", default="example")
@click.option(
    "--port",
    type=click.IntRange(0, 65535),
    default=8050,
    show_default=True,
    help="TCP port (0: any free port).",
)
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on (0.0.0.0 exposes the mission to the network).",
)
@click.option("--no-browser", is_flag=True, help="Do not open the page in a browser.")
@click.option(
    "--save-dir",
    type=click.Path(path_type=Path),
    default=Path("dfswarm-live"),
    show_default=True,
    help="Where the page's 'save on server' buttons write.",
)
@handled  # a warning as one line, a bug as one line (exit 70); the rest is handled here
def serve(scenario: str, port: int, host: str, no_browser: bool, save_dir: Path) -> None:
    """Run SCENARIO live in the browser: paint demand, drag targets, add and lose agents,
    change the law and its gains while the swarm moves."""
    from ...mission.load import load_scenario

    try:
        from .server import LiveUnavailable
        from .server import serve as _serve

        sc = load_scenario(scenario)
        _serve(
            sc,
            host=host,
            port=port,
            open_browser=not no_browser,
            save_dir=save_dir,
            echo=lambda m: click.echo(m, err=m.startswith("warning")),
        )
    except (ValueError, OSError, LiveUnavailable) as exc:  # ScenarioError, LiveError: ValueError
        click.echo(f"error: {' '.join(str(exc).split())}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:  # Ctrl-C is how a live session ends: uvicorn has shut down
        click.echo("dfswarm live: stopped")
