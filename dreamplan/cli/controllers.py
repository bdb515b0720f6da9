"""``dreamplan controllers``: list the registered controllers."""

from __future__ import annotations

import typer

from dreamplan.cli._common import app, err, handle_errors, print_json


@app.command("controllers")
@handle_errors
def controllers_cmd(
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list on stdout."),
) -> None:
    """List the registered controllers (name, package, description)."""
    from dreamplan.control.registry import entries, load_all

    known = entries()
    loaded, errors = load_all()
    rows = [
        {"name": n, "package": known[n].package, "entry_point": known[n].value, "description": c.description}
        for n, c in loaded.items()
    ]
    if as_json:
        print_json(rows)
    else:
        from rich.console import Console
        from rich.table import Table

        table = Table(title="dreamplan controllers")
        for col in ("name", "package", "description"):
            table.add_column(col)
        for r in rows:
            table.add_row(r["name"], r["package"], r["description"])
        Console().print(table)
    for e in errors:
        err(str(e))
    if errors:
        raise typer.Exit(code=2)
