"""``dfswarm schema``: the JSON Schema of mission (or sweep) files, for editors and validators."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def schema_text(sweep: bool = False) -> str:
    """The JSON Schema of mission files (``sweep=True``: of sweep files), as JSON text."""
    if sweep:
        from .sweep_schema import sweep_json_schema

        schema: dict[str, Any] = sweep_json_schema()
    else:
        from ..mission.schema import mission_json_schema

        schema = mission_json_schema()
    return json.dumps(schema, indent=2, ensure_ascii=False) + "\n"


def command():
    """The ``dfswarm schema`` click command."""
    import click

    from .common import handled, out_path

    @click.command(name="schema")
    @click.option("--sweep", is_flag=True, help="The schema of sweep files instead of missions.")
    @click.option("--out", callback=out_path, default=None,
                  help="Write it to this file (default: print it).")  # fmt: skip
    @handled
    def schema_cmd(sweep: bool, out: Path | None) -> None:
        """Write the JSON Schema of mission files (editor completion: see the docs)."""
        from ..output.rundir import check_output_file, write_atomic

        text = schema_text(sweep)
        if out is None:
            click.echo(text, nl=False)
            return
        check_output_file(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
        click.echo(f"{'sweep' if sweep else 'mission'} file schema -> {out}")

    return schema_cmd
