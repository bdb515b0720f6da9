"""Write dreamplan/language/grammar_tables.json: the LALR tables of grammar.lark.

Run after every change of dreamplan/language/grammar.lark (a test fails while the
shipped tables are not those of the grammar):

    python tools/build_grammar_tables.py
"""

from __future__ import annotations

import json
from pathlib import Path

from dreamplan.language import grammar

OUT = Path(grammar.__file__).with_name(grammar.TABLES)


def main() -> None:
    text = Path(grammar.__file__).with_name("grammar.lark").read_text(encoding="utf-8")
    doc = grammar.tables_document(grammar.build_parser(text), text)
    tmp = OUT.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, sort_keys=True, separators=(",", ":")) + "\n", encoding="utf-8")
    tmp.replace(OUT)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
