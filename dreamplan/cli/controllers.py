"""``dreamplan controllers``: list the registered controllers."""

from __future__ import annotations

from typing import Any

import typer

from dreamplan.cli._common import app, err, flag, handle_errors, print_json
from dreamplan.cli.console import console, shown

__all__ = ["controllers_cmd"]


@app.command("controllers")
@handle_errors
def controllers_cmd(as_json: bool = flag("--json", help="Print a JSON list on stdout.")) -> None:
    """List the registered controllers (name, package, description, options).

    A plugin that fails to load, or a name registered by more than one package, is
    named on stderr (exit 2); the other controllers are listed and stay usable.
    """
    from dreamplan.control.registry import entries, load_all, options  # lazy: loads numpy, which --help must not

    known = entries()
    loaded, errors = load_all()
    rows: list[dict[str, Any]] = [
        {
            "name": n,
            "package": known[n].package,
            "entry_point": known[n].value,
            "description": c.description,
            "options": {
                k: v if isinstance(v, (bool, int, float, str, type(None))) else repr(v) for k, v in options(c).items()
            },
        }
        for n, c in loaded.items()
    ]
    if as_json:
        print_json(rows)
    else:
        from rich.table import Table  # lazy: rich's tables only when one is printed

        table = Table(title="dreamplan controllers")
        for col in ("name", "package", "description", "options"):
            table.add_column(col, overflow="fold")
        for r in rows:
            table.add_row(
                shown(r["name"]),
                shown(r["package"]),
                shown(r["description"]),
                shown(", ".join(f"{k}={v}" for k, v in r["options"].items())),
            )
        for e in known.values():
            if e.clashes:
                table.add_row(
                    shown(e.name),
                    shown(" + ".join([e.package, *(c.split(" (")[0] for c in e.clashes)])),
                    "unusable: registered by more than one package",
                    "",
                )
        console().print(table)
    for problem in errors:
        err(str(problem))
    if errors:
        raise typer.Exit(code=2)
