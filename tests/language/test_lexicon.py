"""One lexicon: the front end (tokens, grammar, meaning, the verdict) lists no colour,
block noun or verb of its own; the words are in dreamplan/language/lexicon.json, the
block colours in dreamplan.tasks.COLOURS, the other colour names in the CSS and xkcd
tables. One kind of module still lists words, named here so that no other appears: the
training sentence generator (generator, verdict_families), whose words are the training
data's."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import dreamplan
from dreamplan.language.lexicon import colour_name_rgb, lexicon
from dreamplan.tasks import COLOURS

PKG = Path(dreamplan.__file__).parent
FRONT_END = [
    "language/lexicon.py",
    "language/tokens.py",
    "language/grammar.py",
    "language/meaning.py",
    "language/reference.py",
    "language/words.py",
    "language/vocab.py",
    "planner/verdict.py",
]
STILL_LISTING = {"generator.py", "verdict_families.py"}


def _words() -> set[str]:
    lex = lexicon()
    out = set(COLOURS)
    for cls in ("noun", "put", "pick", "lower", "release"):
        out |= lex.words_of(cls)
    return out


def _word_lists(path: Path) -> list[str]:
    """Where ``path`` lists two or more colours, block nouns or verbs: a set, list or tuple
    of strings, a "...".split(), or a regular expression's alternatives ("red|green")."""
    words, classes = _words(), lexicon().classes
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        items: list[str] = []
        if isinstance(node, (ast.Set, ast.List, ast.Tuple)):
            items = [e.value for e in node.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]
            if items and all(i in classes for i in items):
                continue  # the lexicon's class names ("put", "pick"), not words
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "split"
            and isinstance(node.func.value, ast.Constant)
            and isinstance(node.func.value.value, str)
        ):
            items = node.func.value.value.split()
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "|" in node.value:
            items = [w for alt in re.findall(r"[a-z]+(?:\|[a-z]+)+", node.value) for w in alt.split("|")]
        hit = sorted({i for i in items if i in words})
        if len(hit) >= 2:
            found.append(f"{path.name}:{node.lineno}: {hit[:5]}")
    return found


def test_the_front_end_lists_no_colour_noun_or_verb():
    found = [f for rel in FRONT_END for f in _word_lists(PKG / rel)]
    assert not found, found


def test_only_the_named_modules_still_list_words():
    listing = {p.name for p in (PKG / "language").glob("*.py") if _word_lists(p)}
    assert listing <= STILL_LISTING, listing - STILL_LISTING
    other = [
        f
        for p in PKG.rglob("*.py")
        if "language" not in p.parts and p.name != "tasks.py"
        for f in _word_lists(p)
        if any(c in f for c in COLOURS)
    ]
    assert not other, other  # no colour list anywhere else in the package (tasks.COLOURS is their home)


def test_the_grammar_names_classes_never_words():
    text = (PKG / "language" / "grammar.lark").read_text(encoding="utf-8")
    code = "\n".join(line.split("//")[0] for line in text.splitlines())
    assert '"' not in code and "'" not in code  # no literal terminal: every terminal is a lexicon class
    declared = {t for line in re.findall(r"%declare ([A-Z0-9 ]+)", code) for t in line.split()}
    classes = {c.upper() for c in lexicon().classes if not c.startswith("act:")} | {"JOIN"}
    assert declared <= classes, declared - classes


def test_the_lexicon_file_takes_the_block_colours_from_tasks_and_the_rest_from_the_tables():
    doc = json.loads((PKG / "language" / "lexicon.json").read_text(encoding="utf-8"))
    listed = {w for spec in doc["classes"].values() for w in spec["words"]}
    assert not listed & set(COLOURS)
    assert {lexicon().entries[c] for c in COLOURS} == {"colour"}
    assert all(colour_name_rgb(w) is not None for w in doc["thing_colours"]["words"])
    assert colour_name_rgb("sky blue") is not None and colour_name_rgb("tomato") is not None


def test_the_colours_of_no_block_are_names_of_the_colour_tables_written_once():
    """The colour words an instruction may name that are no block (it is refused: no such block in the
    scene) are the lexicon's, each a name of the CSS or xkcd table, and each written in one set only."""
    from dreamplan.language.generator import OTHER_COLOURS

    basic, other = lexicon().sets["other_basic_colours"], lexicon().sets["other_colours"]
    assert OTHER_COLOURS == basic | other and not basic & other
    assert not OTHER_COLOURS & set(COLOURS)
    assert all(colour_name_rgb(w) is not None for w in OTHER_COLOURS), sorted(OTHER_COLOURS)


def test_warmth_comes_from_the_blocks_hues_and_the_lexicon_values():
    """Red and yellow are the warm blocks by their hues (no colour list); "warmer" and "cold" mean
    what "warm" and "cool" do, so the verdict reads two values only."""
    from dreamplan.language.generator import WARM

    assert WARM == {"red", "yellow"}
    values = lexicon().values
    assert {values[w] for w in ("warm", "warmer")} == {"warm"}
    assert {values[w] for w in ("cool", "cooler", "cold")} == {"cool"}


def test_the_words_the_generator_never_misspells_are_the_lexicons_property_words():
    words = lexicon().property_words()
    assert {"leftmost", "nearest", "warm", "other", "left", "right", "far"} <= words
    assert not words & {"on", "the", "from", "you", "robot"}  # words of property phrases that other classes have
