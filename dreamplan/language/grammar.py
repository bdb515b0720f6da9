"""The grammar (``grammar.lark``) run over the tokens of a sentence: placements in order.

Parsed with lark's LALR(1) parser in strict mode: lark refuses to build a grammar in
which one sentence could be derived two ways (a shift/reduce or reduce/reduce
conflict), so ambiguity is caught when the grammar is written, not left to whichever
alternative matches first (as a PEG parser such as parsimonious would: its ordered
choice hides a second reading); and LALR parses in time linear in the sentence (well
under a millisecond). The lexer is the tokenizer (:mod:`dreamplan.language.tokens`):
each terminal is a lexicon class; runs of commas, "and" and "then" are one ``join``.

:func:`parse` gives a :class:`Reading`: each placement a (pick, place) pair of
:class:`Said` (a block named by a colour word and/or properties such as "leftmost" or
"warm", or the block moved just before), the blocks to keep where they are, and the
tokens each came from. Self-repairs and negations drop what they replace or rule out (the words
repaired or ruled out are checked, not kept); ordering words set the order."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from dreamplan.language.lexicon import lexicon
from dreamplan.language.tokens import Token
from dreamplan.tasks import COLOURS

__all__ = [
    "Said",
    "Reading",
    "GrammarError",
    "parse",
    "TERMINALS",
    "TABLES",
    "build_parser",
    "tables_document",
    "load_tables",
]

#: lexicon classes the grammar reads (filler is left out before parsing)
TERMINALS = (
    "noun",
    "det",
    "coloured",
    "put",
    "pick",
    "lower",
    "release",
    "go",
    "want",
    "gets",
    "with",
    "on",
    "under",
    "to",
    "top",
    "prev",
    "there",
    "arrow",
    "then",
    "and",
    "sep",
    "colon",
    "tower",
    "of",
    "upward",
    "downward",
    "inhand",
    "offtable",
    "down",
    "leave",
    "alone",
    "colour",
    "thing",
    "bottom",
    "middle",
    "state",
    "property",
    "see",
    "reach",
    "first",
    "step1",
    "step2",
    "step3",
    "step4",
    "last",
    "before",
    "after",
    "earlier",
    "repair",
    "neg",
    "also",
    "all",
    "stacks",
    "rest",
    "no",
)
_JOINERS = ("then", "and", "sep")  #: classes read as one JOIN
_NO_JOIN_BEFORE = ("leave", "upward", "downward")  #: a JOIN next to these (or after "tower") is left out
#: what the hand does in a narrative
_MOTIONS = ("hand_lifts", "hand_moves_to", "hand_sets_down", "hand_lowers", "hand_lets_go")


class GrammarError(ValueError):
    """The sentence is not a request of this grammar (what is not read: the message).
    ``why``: where the words parse but say something the grammar does not read, what it
    is ("storey_misplaced": a storey's mark where the tower's order cannot put it;
    "no_direction": storeys that do not say which end of the list is the bottom;
    "nothing_before": the first placement refers to a block placed before it), else "";
    ``said``: the words that say it, as typed ("green on top"), or ""."""

    def __init__(self, message: str, why: str = "", said: str = "") -> None:
        super().__init__(message)
        self.why, self.said = why, said


@dataclass(frozen=True)
class Said:
    """A block as the sentence names it: ``colour`` (the colour word as read, "red",
    "skyblue"; empty when none is said), ``text`` (as typed), ``properties`` (what picks
    it by where it is or its warmth, the lexicon's values: "leftmost", "side_left",
    "warm", "other") and ``previous`` (the block moved just before)."""

    colour: str
    text: str
    properties: tuple[str, ...] = ()
    previous: bool = False

    @property
    def unspecified(self) -> bool:
        """Neither a colour nor a property says which block ("the block", "a cube")."""
        return not self.colour and not self.properties and not self.previous


PREVIOUS = Said("", "(the block placed before)", previous=True)


@dataclass(frozen=True)
class Reading:
    """The grammar's reading: ``placements`` ((pick, place) Said pairs, in the order to
    do them), ``kept`` (blocks to leave where they are), ``plain`` (every placement said
    as "[verb] A on B" or "[verb] A on it": the wording the model was trained on), ``repeated``."""

    placements: tuple[tuple[Said, Said], ...]
    kept: tuple[Said, ...] = ()
    plain: bool = False
    repeated: str = ""  #: a colour named twice in one tower or chain (the tower would loop), or ""
    notes: tuple[str, ...] = ()  #: how it was read where that is not said word for word


TABLES = "grammar_tables.json"
"""The LALR tables lark builds from ``grammar.lark``, shipped beside it (building them
takes about 0.6 s, loading them 20 ms): written by ``python tools/build_grammar_tables.py``,
plain JSON (never a pickle), and used only when they were built from this very grammar
text with this lark version; otherwise the tables are built again."""


def _lexer_class() -> type:
    from lark.lexer import Lexer, Token as LarkToken

    class _Classes(Lexer):
        """The tokens are lexed already: each becomes the terminal of its class, valued by its index."""

        def __init__(self, lexer_conf: Any) -> None:
            pass

        def lex(self, data: Any):  # type: ignore[override]
            for k, cls in data:
                yield LarkToken(cls, str(k))

    return _Classes


def _grammar_text() -> str:
    from importlib import resources

    return resources.files("dreamplan.language").joinpath("grammar.lark").read_text(encoding="utf-8")


def _stamp(text: str) -> dict[str, str]:
    """What a tables file must have been built from: the grammar's sha256 and lark's version."""
    import hashlib

    import lark

    return {"grammar_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(), "lark": lark.__version__}


def build_parser(text: str | None = None) -> Any:
    """Build the strict LALR(1) parser from ``grammar.lark`` (or ``text``): slow, exact."""
    from lark import Lark

    return Lark(_grammar_text() if text is None else text, parser="lalr", lexer=_lexer_class(), strict=True)


def tables_document(parser: Any, text: str) -> dict[str, Any]:
    """``parser``'s tables as a JSON-able document: ``tables`` (the tables as JSON text;
    the lexer class, which is code, is left out and put back when loading) and
    ``stamp`` (:func:`_stamp` of ``text`` and the sha256 of ``tables``)."""
    import hashlib
    import json

    from lark.grammar import Rule
    from lark.lexer import TerminalDef

    data, memo = parser.memo_serialize([TerminalDef, Rule])
    data["parser"]["lexer_conf"]["lexer_type"] = None
    data["options"]["lexer"] = None
    tables = json.dumps({"data": data, "memo": memo}, sort_keys=True, separators=(",", ":"))
    stamp = {**_stamp(text), "tables_sha256": hashlib.sha256(tables.encode("utf-8")).hexdigest()}
    return {"stamp": stamp, "tables": tables}


def _int_keys(pairs: list[tuple[str, Any]]) -> dict[Any, Any]:
    """JSON writes lark's integer keys (states, memo ids) as strings: read them back as ints."""
    return {(int(k) if k.isdigit() else k): v for k, v in pairs}


def load_tables(raw: str, text: str) -> Any:
    """The parser from a tables document ``raw`` (JSON text), or None when it was not
    built from ``text`` with this lark version, its tables do not match their sha256, or
    it cannot be read."""
    import hashlib
    import json

    from lark import Lark

    try:
        doc = json.loads(raw)
        stamp, tables = doc["stamp"], doc["tables"]
        if not isinstance(tables, str) or not isinstance(stamp, dict):
            return None
        if stamp != {**_stamp(text), "tables_sha256": hashlib.sha256(tables.encode("utf-8")).hexdigest()}:
            return None
        both = json.loads(tables, object_pairs_hook=_int_keys)
        lexer = _lexer_class()
        both["data"]["parser"]["lexer_conf"]["lexer_type"] = lexer
        both["data"]["options"]["lexer"] = lexer
        return Lark._load_from_dict(both["data"], both["memo"])
    except Exception:  # noqa: BLE001 - a stale or damaged file: build the tables instead
        return None


@lru_cache(maxsize=1)
def _parser() -> Any:
    from importlib import resources

    text = _grammar_text()
    try:
        raw = resources.files("dreamplan.language").joinpath(TABLES).read_text(encoding="utf-8")
    except OSError:
        raw = ""
    return (load_tables(raw, text) if raw else None) or build_parser(text)


def _terminals(toks: list[Token]) -> list[tuple[int, str]]:
    """(token index, terminal) per terminal: runs of joiners as one JOIN, none where not
    needed; punctuation next to a self-repair is left out (a "then" there is kept: "put
    red on blue, after that, oops, green on red" is not one repair)."""
    out: list[tuple[int, str]] = []
    punct: list[bool] = []  #: per terminal: a JOIN of punctuation only
    for k, t in enumerate(toks):
        if t.cls in _JOINERS:
            if not out or out[-1][1] != "JOIN":
                out.append((k, "JOIN"))
                punct.append(True)
            punct[-1] = punct[-1] and t.cls == "sep"
            continue
        if t.cls in _NO_JOIN_BEFORE and out and out[-1][1] == "JOIN":
            out.pop()
            punct.pop()
        out.append((k, t.cls.upper()))
        punct.append(False)

    def left_out(i: int) -> bool:
        if out[i][1] != "JOIN":
            return False
        before = out[i - 1][1] if i > 0 else ""
        after = out[i + 1][1] if i + 1 < len(out) else ""
        return (
            before == "TOWER"
            or after.lower() in _NO_JOIN_BEFORE
            or (punct[i] and bool({"REPAIR", "NO"} & {before, after}))
        )

    return [x for i, x in enumerate(out) if not left_out(i)]


def _one_repair(toks: list[Token]) -> list[Token]:
    """``toks`` with a run of self-repair words ("sorry, I mean", "oops -- no wait") kept as
    its first: one repair, said with more words (the punctuation between them left out)."""
    out: list[Token] = []
    for t in toks:
        if t.cls == "repair":
            j = len(out)
            while j > 0 and out[j - 1].cls == "sep":
                j -= 1
            if j > 0 and out[j - 1].cls == "repair":
                del out[j:]
                continue
        out.append(t)
    return out


def parse(tokens: tuple[Token, ...] | list[Token]) -> Reading:
    """The reading of ``tokens`` (filler left out by the caller); raises :class:`GrammarError`
    when they are not one request."""
    from lark.exceptions import LarkError

    toks = list(tokens)
    if any(t.cls not in TERMINALS for t in toks):
        raise GrammarError("words outside the grammar: " + ", ".join(t.said for t in toks if t.cls not in TERMINALS))
    while toks and toks[-1].cls == "sep":
        toks.pop()
    while toks and toks[0].cls in ("sep", "and"):  # "and" first joins nothing ("step back and put ...")
        toks.pop(0)
    if toks and toks[0].cls == "repair":  # "no, put red on blue", "sorry. put ...": it corrects nothing said
        cut = 1 if toks[0].value[-1] in ",.!" else 2 if len(toks) > 1 and toks[1].cls == "sep" else 0
        if cut and len(toks) > cut and toks[cut].cls in ("put", "pick"):
            toks = toks[cut:]
    if len(toks) > 1 and toks[-1].cls == "repair" and lexicon().values.get(toks[-1].value) == "apology":
        toks.pop()  # "put red on blue, sorry": an apology after the request corrects nothing
        while toks and toks[-1].cls == "sep":
            toks.pop()
    toks = _one_repair(toks)
    if not toks:
        raise GrammarError("nothing to read")
    try:
        tree = _parser().parse(_terminals(toks))
    except LarkError as e:
        raise GrammarError(str(e).splitlines()[0]) from None
    return _Meaning(toks).reading(tree)


class _Meaning:
    """Tree -> :class:`Reading` (the tokens the tree's leaves index)."""

    def __init__(self, toks: list[Token]) -> None:
        self.toks = toks
        self.notes: list[str] = []

    def reading(self, tree: Any) -> Reading:
        top = next(c for c in tree.children if hasattr(c, "data"))  # after "first", if said
        if top.data == "tower":  # "I want" before the tower says nothing more
            top = next(c for c in top.children if hasattr(c, "data"))
        steps = list(top.children) if top.data in ("steps", "numbered", "said_in_order") else [top]
        if top.data == "said_reversed":
            steps = [c for c in top.children if hasattr(c, "data")][::-1]
        if top.data.startswith("repaired_"):
            return self._repaired(top)
        if top.data.startswith("negated_"):
            return self._negated(top)
        if top.data == "narrative":  # the placements and blocks to keep said after the hand's motions
            steps += [c for c in top.children if hasattr(c, "data") and c.data not in _MOTIONS + ("ref",)]
        out: list[tuple[Said, Said]] = []
        kept: list[Said] = []
        plain = True
        repeated = ""
        for node in steps:
            if not hasattr(node, "data"):
                continue
            if node.data == "it_step":  # "put it on blue" first: no block said before it, the block is open
                if kept:  # "leave blue alone and put it on green": is "it" blue?
                    raise GrammarError("'it' after a block to keep")
                it = next(self.toks[int(t.value)] for t in node.children if not hasattr(t, "data") and t.type == "PREV")
                out.append((Said("", it.said), self._refs(node)[0]))
                plain = False
                continue
            if node.data == "kept":
                kept += self._refs(node)
                continue
            # the model was trained on placements said in the order to do them
            plain = plain and node.data in ("on_step", "top_step") and top.data != "said_reversed"
            step = self._step(node)
            if len(step) > 1:  # a tower or chain: each block once
                named = [c for c in [step[0][1].colour] + [a.colour for a, _ in step] if c]
                repeated = repeated or next((c for c in named if named.count(c) > 1), "")
            out += step
        if top.data == "said_reversed" and any(s.previous for pair in out for s in pair):
            # "put green on it after red on blue": which block "it" is depends on the order said
            raise GrammarError("a placement said with its order refers to another block")
        if out and (out[0][0].previous or out[0][1].previous):  # "green on top" with nothing placed before it
            raise GrammarError("the first placement refers to a block placed before it", why="nothing_before")
        return Reading(tuple(out), tuple(kept), plain, repeated, tuple(self.notes))

    def _repaired(self, node: Any) -> Reading:
        """The placements a self-repair leaves: the step after REPAIR (and those said after
        it), or the first step with its place or its block to move replaced (a tower or
        chain is not repaired)."""
        parts = [c for c in node.children if hasattr(c, "data")]
        if node.data == "repaired_pick":
            refs = [self._said(c) for c in parts]
            pair = (refs[1], refs[2])
        elif node.data == "repaired_it":  # "it" is the block the repaired placement moves, put on the new place
            first = self._step(parts[0])
            if len(first) != 1:
                raise GrammarError("a self-repair of a tower or chain")
            pair = (first[0][0], self._step(parts[1])[0][1])
        else:
            first = self._step(parts[0])
            if len(first) != 1:
                raise GrammarError("a self-repair of a tower or chain")
            if node.data == "repaired_step":
                second = self._step(parts[1])
                if len(second) != 1:
                    raise GrammarError("a self-repair by a tower or chain")
                pair = second[0]
                if len(parts) > 2:  # placements said after the repaired one, in order
                    if pair[0].previous or pair[1].previous:
                        raise GrammarError("a self-repair that refers to a block placed before")
                    rest, repeated = [], ""
                    for part in parts[2:]:
                        step = self._step(part)
                        named = [c for c in [step[0][1].colour] + [a.colour for a, _ in step] if c]
                        if len(step) > 1:  # a tower or chain: each block once
                            repeated = repeated or next((c for c in named if named.count(c) > 1), "")
                        rest += step
                    return Reading((pair, *rest), (), False, repeated)
            else:
                pair = (first[0][0], self._said(parts[1]))
                if len(parts) > 2:  # placements said after the repaired one, in order
                    if pair[0].previous or pair[1].previous:
                        raise GrammarError("a self-repair that refers to a block placed before")
                    rest: list[tuple[Said, Said]] = []
                    for part in parts[2:]:
                        rest += self._step(part)
                    return Reading((pair, *rest), (), False, _looping([pair, *rest]))
        if pair[0].previous or pair[1].previous:
            raise GrammarError("a self-repair that refers to a block placed before")
        same = pair[0].colour if pair[0].colour and pair[0].colour == pair[1].colour else ""
        return Reading((pair,), (), False, same)

    def _negated(self, node: Any) -> Reading:
        """The one placement a sentence with a negation asks for. Every block in it must be
        named by its colour (a negation that narrows a block named otherwise, "put a
        block on blue, not red", is not read), and no block ruled out may be one asked
        for ("put red on blue, not on blue", "don't put red on blue, put green on blue"
        are not read)."""
        parts = [c for c in node.children if hasattr(c, "data")]
        rest: list[tuple[Said, Said]] = []  # placements said after the one the negation is about, in order
        if node.data in ("negated_first", "negated_block_first"):
            for part in parts[2:]:
                rest += self._step(part)
            parts = parts[:2]
        if node.data == "negated_pick":
            refs = [self._said(c) for c in parts]
            pair, ruled_out = (refs[0], refs[2]), [refs[1]]
        elif node.data in ("negated_block", "negated_block_first"):  # a block ruled out, in either role
            said_first = node.data == "negated_block_first"  # "no blue, red on green"
            asked = self._step(parts[1 if said_first else 0])
            if len(asked) != 1:
                raise GrammarError("a negation after a tower or chain")
            pair, ruled_out = asked[0], [self._said(parts[0 if said_first else 1])]
            if ruled_out[0].colour in (pair[0].colour, pair[1].colour):
                raise GrammarError("a block both ruled out and asked for")
        elif node.data == "negated_fronted":  # the place ruled out, then the step with its place put first
            asked = self._step(parts[1])
            pair, ruled_out = asked[0], [self._said(parts[0])]
        elif node.data == "negated_place":
            asked = self._step(parts[0])
            if len(asked) != 1:
                raise GrammarError("a negation after a tower or chain")
            pair, ruled_out = asked[0], [self._said(parts[1])]
        else:
            if node.data == "negated_second":
                self._no_between(node)
            no, yes = (parts[0], parts[1]) if node.data == "negated_first" else (parts[1], parts[0])
            asked, forbidden = self._step(yes), self._step(no)
            if len(asked) != 1 or len(forbidden) != 1:
                raise GrammarError("a negation with a tower or chain")
            pair, ruled_out = asked[0], list(forbidden[0])
            if node.data == "negated_first" and pair[0].previous:  # "don't put red on blue, put it on green"
                pair, ruled_out = (ruled_out[0], pair[1]), ruled_out[1:]
        said = [*pair, *ruled_out, *(s for placement in rest for s in placement if not s.previous)]
        if any(s.previous or not s.colour or s.properties for s in said):
            raise GrammarError("a negation about a block not named by its colour")
        role = {"negated_pick": 0, "negated_place": 1, "negated_fronted": 1}.get(node.data)
        same = [s.colour for s in ruled_out[-1:]] if role is None else [s.colour for s in ruled_out]
        if pair[1 if role is None else role].colour in same:
            # "don't put red on blue, put green on blue": is blue to be used or not? not read here (the
            # block ruled out somewhere else is: "never put yellow on green, put yellow on red")
            raise GrammarError("a block both ruled out and asked for in the same role")
        if rest and any(s.colour in {r.colour for r in ruled_out} for placement in rest for s in placement):
            raise GrammarError("a block ruled out and then asked for")  # "no blue, red on green, blue on red"
        if rest:
            return Reading((pair, *rest), (), False, _looping([pair, *rest]))
        return Reading((pair,), (), False, pair[0].colour if pair[0].colour == pair[1].colour else "")

    def _no_between(self, node: Any) -> None:
        """A bare "no" between two placements ("put green on blue, no blue on green"): it
        may take the first back (a self-repair said without its comma) or rule the second
        out, and people say both; raises unless "and" or "but" comes just before it ("put
        green on yellow but no red on blue" rules red on blue out)."""
        leaf = next((t for t in node.children if not hasattr(t, "data") and t.type == "NO"), None)
        if leaf is None:
            return
        k = int(leaf.value)
        if k > 0 and self.toks[k - 1].cls == "and":
            return
        raise GrammarError("a bare 'no' between two placements", "no_between", self._words(node))

    def _leaves(self, node: Any) -> list[Token]:
        """The tokens under ``node``, in the order said."""
        if not hasattr(node, "data"):
            return [self.toks[int(node.value)]]
        return [t for c in node.children for t in self._leaves(c)]

    def _words(self, node: Any) -> str:
        """The words under ``node`` as typed, in the order said ("green on top")."""
        return " ".join(t.said for t in self._leaves(node))

    def _said(self, ref: Any) -> Said:
        leaves = [self.toks[int(t.value)] for t in ref.children]
        colour = next((t.value for t in leaves if t.cls in ("colour", "thing")), "")
        props = tuple(dict.fromkeys(lexicon().values[t.value] for t in leaves if t.cls == "property"))
        return Said(colour, " ".join(t.said for t in leaves), props)

    def _refs(self, node: Any) -> list[Said]:
        return [self._said(c) for c in node.children if hasattr(c, "data") and c.data == "ref"]

    def _step(self, node: Any) -> list[tuple[Said, Said]]:
        r = self._refs(node)
        kind = node.data
        if kind in ("on_step", "arrow_step", "go_step", "want_on"):
            return [(r[0], r[1])]
        if kind == "see_step":  # the block seen, on the place the step after it says
            return [
                (r[0], self._step(next(c for c in node.children if hasattr(c, "data") and c.data == "it_step"))[0][1])
            ]
        if kind == "it_step":
            return [(PREVIOUS, r[0])]
        if kind == "fronted_step":
            return [(r[1], r[0])]
        if kind in ("top_step", "go_top"):
            return [(r[0], PREVIOUS)]
        if kind in ("want_under", "gets_step", "with_step"):
            return [(r[1], r[0])]
        if kind in ("on_chain", "arrow_chain", "tower_from_top"):
            return _upwards(r[::-1])
        if kind == "under_chain":
            return _upwards(r)
        if kind == "tower_up":
            return _upwards(self._listed(node))
        if kind == "tower_marked":
            return self._storeys(node)
        if kind == "tower_all":
            return self._all_four(node)
        if kind == "tower_down":
            return _upwards(self._listed(node)[::-1])
        if kind == "narrative":
            return self._narrative(node, r[0])
        raise GrammarError(f"no meaning for {kind}")  # pragma: no cover - every rule has one

    def _storeys(self, node: Any) -> list[tuple[Said, Said]]:
        """A tower of storeys, each with where it stands or none: the direction the list is
        said in (after it, else the first storey's mark, else "on top" / "last" on the last
        storey: bottom first), and every mark where the direction puts it."""
        lst = next(c for c in node.children if hasattr(c, "data") and c.data == "storeys")
        storeys = [st for st in lst.children if hasattr(st, "data") and st.data == "storey"]
        said = [(self._said(next(c for c in st.children if hasattr(c, "data"))), self._marks(st)) for st in storeys]
        if len(said) > 2 and said[-1][1] and not any(m for _, m in said[:-1]):
            # "green, red and blue, green at the base": the last names an end of the list again, with its mark
            again, mark = said[-1]
            ends_named = [i for i in (0, len(said) - 2) if again.colour and said[i][0] == again]
            if ends_named and not again.properties:
                said = said[:-1]
                said[ends_named[0]] = (said[ends_named[0]][0], mark)
        ends = [self.toks[int(t.value)].cls for t in node.children if not hasattr(t, "data")]
        first, last = said[0][1], said[-1][1]
        if "upward" in ends or (not ends[-1:] == ["downward"] and first in ("bottom", "first")):
            up = True
        elif "downward" in ends or first == "top":
            up = False
        elif not first and last in ("top", "last"):
            up = True
        elif not first and last == "bottom":  # "red, green and blue at the bottom"
            up = False
        else:
            inner = next((k for k in range(1, len(said) - 1) if said[k][1] not in ("", "middle")), None)
            if inner is not None:  # "blue, then red, then green on top, then yellow": green is not the top
                words = self._words(storeys[inner])
                raise GrammarError("a storey marked as an end, in the middle of the list", "storey_misplaced", words)
            raise GrammarError("a tower whose storeys do not say which end is the bottom", "no_direction")
        refs = [r for r, _ in said] if up else [r for r, _ in said][::-1]
        marks = [m for _, m in said] if up else [m for _, m in said][::-1]
        placed = storeys[: len(said)] if up else storeys[: len(said)][::-1]  # each storey's node, bottom first
        n = len(refs)
        for i, m in enumerate(marks):
            fits = {
                "bottom": i == 0,
                "first": i == 0,
                "top": i == n - 1,
                "last": i == n - 1,
                "middle": 0 < i < n - 1,
                "under": not up,
                "on_previous": up and i > 0,
                "": True,
            }[m]
            if not fits:  # "blue, then red, then green on top, then yellow": which block is on top?
                words = self._words(placed[i])
                raise GrammarError("a storey said where the tower's order cannot put it", "storey_misplaced", words)
        return _upwards(refs)

    def _all_four(self, node: Any) -> list[tuple[Said, Said]]:
        """The tower of all four blocks: each block said where it stands (bottom or first,
        top or last, by its colour), the others in the colour order (``tasks.COLOURS``)."""
        at: dict[int, str] = {}
        for pl in (c for c in node.children if hasattr(c, "data") and c.data == "placed"):
            ref = self._said(next(c for c in pl.children if hasattr(c, "data")))
            end = 0 if self._marks(pl) in ("bottom", "first") else len(COLOURS) - 1
            if ref.colour not in COLOURS or ref.properties or end in at or ref.colour in at.values():
                raise GrammarError("a tower of all four with a block not said by its colour, or twice")
            at[end] = ref.colour
        rest = iter(c for c in COLOURS if c not in at.values())
        order = [at[k] if k in at else next(rest) for k in range(len(COLOURS))]
        self.notes.append(
            "a tower of all four blocks; the blocks whose place is not said are read in the conventional order "
            f"(the colour order {', '.join(COLOURS)}): {', '.join(order)} from the bottom up"
        )
        return _upwards([Said(c, c) for c in order])

    def _marks(self, storey: Any) -> str:
        """Where a storey stands, as said: "bottom", "middle", "top", "first", "last", "under",
        "on_previous" or ""."""
        toks = [self.toks[int(t.value)] for t in storey.children if not hasattr(t, "data")]
        if toks and toks[0].cls == "top" and " " in toks[0].value and toks[0].value.split(" ")[-1] != "top":
            return "on_previous"  # "green on it", "red on top of that": on the storey said before
        return toks[0].cls if toks else ""

    def _listed(self, node: Any) -> list[Said]:
        lst = next(c for c in node.children if hasattr(c, "data") and c.data == "listed")
        return self._refs(lst)

    def _narrative(self, node: Any, held: Said) -> list[tuple[Said, Said]]:
        """The hand takes ``held``; the destination is the block it is moved to or lowered
        onto, the same one each time it is said; moved only "to" or "above" a block, the
        hand must then lower or let go."""
        places: list[Said] = []
        lowered_after = False
        for m in node.children:
            if not hasattr(m, "data") or m.data not in _MOTIONS:
                continue
            refs = self._refs(m)
            if m.data in ("hand_moves_to", "hand_lowers") and refs:
                places += refs
                lowered_after = m.data == "hand_lowers" or any(
                    self.toks[int(t.value)].cls == "on" for t in m.children if not hasattr(t, "data")
                )
            elif m.data in ("hand_lowers", "hand_lets_go", "hand_sets_down"):
                lowered_after = lowered_after or bool(places)
        if not places or len({(p.colour, p.properties) for p in places}) != 1 or not lowered_after:
            raise GrammarError("the hand's destination is not one block it is lowered onto")
        return [(held, places[-1])]


def _looping(pairs: list[tuple[Said, Said]]) -> str:
    """A colour that a chain of placements, each on the block moved before, names twice
    (the tower would loop), or ""."""
    for k in range(1, len(pairs)):
        if pairs[k][1].previous or pairs[k][1].colour == pairs[k - 1][0].colour:
            named = [pairs[0][1].colour] + [a.colour for a, _ in pairs[: k + 1]]
            named = [c for c in named if c]
            twice = next((c for c in named if named.count(c) > 1), "")
            if twice:
                return twice
    return ""


def _upwards(bottom_first: list[Said]) -> list[tuple[Said, Said]]:
    """A tower listed from the bottom: each block on the one below, bottom storey first."""
    if len(bottom_first) < 2:
        raise GrammarError("a tower of one block")
    return [(bottom_first[k + 1], bottom_first[k]) for k in range(len(bottom_first) - 1)]
