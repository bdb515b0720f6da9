"""The shipped LALR tables (grammar_tables.json) are those of grammar.lark, and a stale
or damaged tables file is never used: the parser is then built from the grammar."""

from __future__ import annotations

import json
from importlib import resources

from dreamplan.language import grammar


def _files() -> tuple[str, str]:
    pkg = resources.files("dreamplan.language")
    return pkg.joinpath("grammar.lark").read_text(encoding="utf-8"), pkg.joinpath(grammar.TABLES).read_text(
        encoding="utf-8"
    )


def _readings(parser, monkeypatch) -> list[object]:  # noqa: ANN001
    """What the grammar reads in every corpus sentence with ``parser``: a Reading, or
    "not read" where it raises GrammarError."""
    from corpus import corpus

    from dreamplan.language.tokens import tokenize

    monkeypatch.setattr(grammar, "_parser", lambda: parser)
    out: list[object] = []
    for line in corpus():
        try:
            out.append(grammar.parse(tokenize(line.sentence).tokens))
        except grammar.GrammarError:
            out.append("not read")
    return out


def test_the_shipped_tables_read_every_corpus_sentence_as_the_grammar_does(monkeypatch):
    # lark numbers the states differently from one build to the next, so what is compared
    # is what the two parsers read, over the whole corpus
    text, raw = _files()
    loaded = grammar.load_tables(raw, text)
    assert loaded is not None, "grammar.lark changed: run python tools/build_grammar_tables.py"
    shipped = _readings(loaded, monkeypatch)
    built = _readings(grammar.build_parser(text), monkeypatch)
    assert shipped == built and sum(r != "not read" for r in built) > 300


def test_tables_of_another_grammar_or_a_damaged_file_are_not_used():
    text, raw = _files()
    assert grammar.load_tables(raw, text + "\n// changed\n") is None
    assert grammar.load_tables(raw[: len(raw) // 2], text) is None
    doc = json.loads(raw)
    doc["stamp"]["lark"] = "0.0.0"
    assert grammar.load_tables(json.dumps(doc), text) is None
    # the tables changed (two rule names swapped, say) but the stamp left as it was
    doc = json.loads(raw)
    doc["tables"] = doc["tables"].replace('"origin"', '"0rigin"', 1)
    assert doc["tables"] != json.loads(raw)["tables"]
    assert grammar.load_tables(json.dumps(doc), text) is None
    assert grammar.load_tables("[" * 100 + "]" * 100, text) is None
