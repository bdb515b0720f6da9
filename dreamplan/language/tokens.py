"""The one tokenizer and spelling corrector: text -> the lexicon's classes.

Each word or phrase of the text becomes one :class:`Token` whose class is its lexicon
class (:mod:`dreamplan.language.lexicon`; phrases are matched longest first), ``colour``
for a colour word (a block colour, a CSS or xkcd colour name, a shade and its colour:
"light green", "sky blue"), ``thing`` for a colour name that is also a thing ("lemon"),
or ``unknown``. A word the lexicon does not know is corrected towards the lexicon only,
with rapidfuzz's optimal-string-alignment distance (a transposition costs 1): letters
tripled ("yelllow"), two known words glued ("placeblue"), a shortened colour word (its
letters kept in order: "ylw", "grn"), or one edit (two for words of 7 letters and more;
a word of three letters only by a swap or a missing letter). A common English word
(:func:`dreamplan.language.words.common_words`) is never read as another word."""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field
from functools import lru_cache

from dreamplan.language.lexicon import colour_name_rgb, lexicon
from dreamplan.language.words import common_words
from dreamplan.tasks import COLOURS

__all__ = ["Token", "Tokens", "tokenize"]


@dataclass(frozen=True)
class Token:
    """One word or phrase: ``cls`` (its lexicon class, ``colour``, ``thing`` or
    ``unknown``), ``value`` (the word as read: the lexicon's entry, or the colour name
    without spaces, "skyblue") and ``said`` (as typed)."""

    cls: str
    value: str
    said: str


@dataclass(frozen=True)
class Tokens:
    """The tokens of a text, its typo corrections {said: read} and unknown words (as said, in
    order); ``readings``: when a word is a typo of two lexicon words ("piee": piece or pile),
    the tokens with each (at most :data:`MAX_READINGS`), the word itself left unknown in
    ``tokens``: the grammar decides which reads (:func:`dreamplan.language.meaning.read`)."""

    tokens: tuple[Token, ...]
    corrections: dict[str, str] = field(default_factory=dict)
    unknown: tuple[str, ...] = ()
    readings: tuple["Tokens", ...] = ()  #: where a typo is near two words: the tokens for each way to read it
    slips: int = 0  #: how unlikely the slips this reading supposes are (:func:`_edit_kind`, summed)

    def classes(self) -> list[str]:
        return [t.cls for t in self.tokens]


_PIECES = re.compile(r"-->|->|=>|[→⇒⟶➔➜]|\.\.\.|--|[,;:.!?&]|[a-z0-9']+|\S")


def _normalised(text: str) -> list[str]:
    """Lower case, accents and apostrophe kinds folded, hyphens between letters as spaces; the pieces."""
    plain = "".join(ch for ch in unicodedata.normalize("NFKD", text) if not unicodedata.combining(ch)).lower()
    plain = re.sub(r"[\u2018\u2019\u02bc`\u00b4]", "'", plain)
    plain = re.sub(r"(?<=[a-z0-9])-(?=[a-z])", " ", plain)  # "sky-blue", "3-block"
    out: list[str] = []
    for p in _PIECES.findall(plain):
        if len(p) > 2 and p[0] == "'" and p[-1] == "'":  # a word in single quotes: 'blue'
            p = p[1:-1]
        p = lexicon().spellings.get(p, p)
        stem = p[:-2] if p.endswith("'s") else ""
        # "red's on blue": the block and "is" (a possessive, "blue's side", is no block's name either)
        out += [stem, "is"] if stem and (stem in COLOURS or lexicon().entries.get(stem) == "noun") else [p]
    return out


@lru_cache(maxsize=1)
def _single_words() -> tuple[frozenset[str], tuple[str, ...]]:
    """(every word of the lexicon, its phrases' words too; the words a typo may be corrected
    to: colours first)."""
    entries = lexicon().entries
    singles = frozenset(w for w, c in entries.items() if " " not in w and w.isalpha() and not c.startswith("act:"))
    inside = frozenset(w for e in entries if " " in e for w in e.split(" ") if w.isalpha())
    # the plural of a block's name ("cbues" is a typo of "cubes"); read back by _stem
    plurals = frozenset(n + ("es" if n.endswith(("s", "x")) else "s") for n in singles if entries[n] == "noun")
    rest = sorted(w for w in singles | inside | plurals if w not in COLOURS and len(w) >= 3)
    return singles | inside | plurals, (*COLOURS, *rest)


@lru_cache(maxsize=1)
def _in_phrases() -> frozenset[str]:
    """The words of the lexicon's phrases other than politeness ("robot" of "closest to the robot")."""
    return frozenset(
        w for e, c in lexicon().entries.items() if " " in e and c != "filler" for w in e.split(" ") if w.isalpha()
    )


def _politeness(word: str) -> bool:
    """``word`` is politeness only (a typo of it is read as it only when five letters or more: "plese",
    never "mat" for "mate")."""
    return lexicon().entries.get(word) == "filler" and word not in _in_phrases()


_INFLECTED = ("ing", "ed", "es", "s")


def _stem(word: str) -> str | None:
    """The lexicon's form of an inflected verb or a plural noun ("placed", "sitting", "cubes"), or None."""
    entries = lexicon().entries
    for suf in _INFLECTED:
        if word.endswith(suf) and len(word) > len(suf) + 2:
            stem = word[: -len(suf)]
            for cand in (stem, stem + "e", stem[:-1] if len(stem) > 2 and stem[-1] == stem[-2] else ""):
                if cand and entries.get(cand) in ("put", "pick", "lower", "noun", "go"):
                    return cand
    return None


def _colour(words: list[str], i: int) -> tuple[int, str] | None:
    """(words used, colour name) of the colour word starting at ``words[i]``: a three-word
    name ("fire engine red"), a shade and a colour ("light green"), a two-word name ("sky
    blue"), or one name; or None."""
    lex = lexicon()
    w = words[i]
    three = words[i : i + 3]
    if len(three) == 3 and all(x.isalpha() and x not in COLOURS for x in three[:2]):
        if colour_name_rgb("".join(three)) is not None:  # "fire engine red"
            return 3, "".join(three)
    if i + 1 < len(words) and words[i + 1].isalpha():
        pair = w + words[i + 1]
        if (
            (colour_name_rgb(pair) is not None or (lex.entries.get(w) == "shade" and words[i + 1] in COLOURS))
            and lex.entries.get(words[i + 1]) not in ("noun", "coloured")
            and not (w in COLOURS and words[i + 1] in COLOURS)
        ):  # "blue green" is two blocks
            return 2, pair if colour_name_rgb(pair) is not None else words[i + 1]
    if w in COLOURS:
        return 1, w
    if w.isalpha() and lex.entries.get(w) is None and colour_name_rgb(w) is not None:
        return 1, w
    return None


@lru_cache(maxsize=4096)
def _corrected(word: str) -> tuple[tuple[str, ...], ...]:
    """The ways an unknown word is a typo of lexicon words (each a tuple of one word, or two
    for glued words), nearest first; empty when it is none."""
    from rapidfuzz.distance import OSA
    from rapidfuzz.process import extract

    known, targets = _single_words()
    if not word.isalpha() or len(word) < 2:
        return ()
    abbreviated = [c for c in COLOURS if c[0] == word[0] and len(word) < len(c) and _subsequence(word, c)]
    if len(abbreviated) == 1 and len(word) >= lexicon().min_abbreviation and not set(word) & set("aeiou"):
        return ((abbreviated[0],),)  # a colour's consonants ("rd", "grn", "ylw"), even where also a word
    if word in common_words():
        return _common_corrected(word)
    squeezed = re.sub(r"(.)\1\1+", r"\1\1", word)  # "yelllow" -> "yellow"
    if squeezed != word and squeezed in known:
        return ((squeezed,),)
    if len(abbreviated) == 1 and len(word) >= lexicon().min_abbreviation:
        return ((abbreviated[0],),)
    entries = lexicon().entries
    glued = [
        (word[:k], word[k:])
        for k in range(2, len(word) - 1)  # two words of the lexicon; politeness glued only whole ("pleaseput")
        if word[:k] in entries and word[k:] in entries and (not _politeness(word[:k]) or k >= 4)
    ]
    glue: tuple[tuple[str, ...], ...] = (glued[0],) if len(glued) == 1 else ()
    if len(word) < 3:
        return glue
    limit = 1 if len(word) <= 6 else 2
    found = extract(word, targets, scorer=OSA.distance, score_cutoff=limit, limit=None)
    if len(word) < 5:  # a short typo is never read as politeness: "mat" is not "mate"
        found = [f for f in found if not _politeness(f[0])]
    if not found:
        return glue
    best = min(d for _, d, _ in found)
    near = [w for w, d, _ in found if d == best]
    near = sorted(near, key=lambda w: _edit_kind(word, w))  # the likeliest slip first
    if len(word) == 3:  # a three-letter word only by a swap or a missing letter ("rde", "gren"; never "bed")
        near = [w for w in near if sorted(w) == sorted(word) or len(w) == 4]
    near = [w for w in near if w in COLOURS] or near
    classes = {lexicon().entries.get(w) for w in near}
    if len(classes) == 1 and None not in classes:  # words of one class mean the same to the grammar
        near = near[:1]
    if not glue:
        return tuple((w,) for w in near)
    # glued words ("onthe") or a one-letter slip ("upno": upon, "amtop": atop): the grammar decides,
    # a swap of two letters first, then the words glued
    swaps = [(w,) for w in near if _edit_kind(word, w) == 0]
    return (*swaps, *glue, *((w,) for w in near if (w,) not in swaps))


def _swap(typed: str, word: str) -> bool:
    """``typed`` is ``word`` with two neighbouring letters swapped."""
    diff = [k for k in range(len(word)) if typed[k] != word[k]]
    return (
        len(diff) == 2
        and diff[1] == diff[0] + 1
        and typed[diff[0]] == word[diff[1]]
        and typed[diff[1]] == word[diff[0]]
    )


def _edit_kind(typed: str, word: str) -> int:
    """How likely a slip of one edit turned ``word`` into ``typed``, most likely first: two
    letters swapped (0), a letter or a space left out (1), one too many (2), one wrong (3)."""
    if typed == word:
        return 1  # two words glued: a space left out
    if len(typed) == len(word):
        return 0 if sorted(typed) == sorted(word) else 3
    return 1 if len(typed) < len(word) else 2


@lru_cache(maxsize=4096)
def _common_corrected(word: str) -> tuple[tuple[str, ...], ...]:
    """The words a common English word may be a typo of: only words that change nothing of
    what is done (politeness, five letters or more: "tanks" -> "thanks") or a word of one of
    the lexicon's phrases ("farthest form you", "be so kid as to"), which :func:`_tokens`
    keeps only where the phrase is then read whole."""
    from rapidfuzz.distance import OSA
    from rapidfuzz.process import extract

    if len(word) < 3:
        return ()
    entries = lexicon().entries
    targets = sorted(
        _phrase_words() | {w for w, c in entries.items() if c == "filler" and len(word) >= 5 and w.isalpha()}
    )
    found = [f for f in extract(word, targets, scorer=OSA.distance, score_cutoff=1, limit=None) if f[0] != word]
    if len(word) == 3:
        found = [f for f in found if sorted(f[0]) == sorted(word) or len(f[0]) == 4]
    kinds = {w: _edit_kind(word, w) for w, _, _ in found}
    near = [w for w in kinds if kinds[w] == min(kinds.values())]
    return ((near[0],),) if len(near) == 1 else ()


@lru_cache(maxsize=1)
def _phrase_words() -> frozenset[str]:
    """The words of the lexicon's phrases ("kind" of "be so kind as to", "from" of "farthest from you")."""
    entries = lexicon().entries
    return frozenset(w for e in entries if " " in e for w in e.split(" ") if w.isalpha())


def _phrase(words: list[str], i: int) -> tuple[str, int] | None:
    """(class, words used) of the longest lexicon entry starting at ``words[i]`` that is
    not a colour word (those are read by :func:`_colour`), or None."""
    lex = lexicon()
    for n in range(min(lex.longest, len(words) - i), 0, -1):
        cls = lex.entries.get(" ".join(words[i : i + n]))
        if cls is not None and cls != "colour":
            if n == 1 and cls == "shade" and _colour(words, i) is not None:
                return None
            if (
                n > 1
                and cls in ("top", "prev")
                and lex.entries.get(words[i + n - 1]) == "det"
                and _names_block(words, i + n)
            ):
                continue  # "on that" before a block's name ("on that yellow box") is "on" + "that yellow box"
            return cls, n
    return None


def _ends_in_noun(phrase: str) -> bool:
    """The last word of ``phrase`` is a block's name ("every one"), alone or inflected ("the blocks")."""
    last = phrase.split(" ")[-1]
    return lexicon().entries.get(last) == "noun" or _stem(last) is not None


def _names_block(words: list[str], i: int) -> bool:
    """``words[i]`` begins a block's name (a colour word, a block noun or a property)."""
    if i >= len(words):
        return False
    return _colour(words, i) is not None or lexicon().entries.get(words[i]) in ("noun", "property", "shade")


def _subsequence(short: str, long: str) -> bool:
    it = iter(long)
    return all(ch in it for ch in short)


MAX_READINGS = 8  #: the most ways of reading a sentence's typos that are tried


def _spelled(words: list[str]) -> tuple[list[tuple[tuple[str, ...], ...]], dict[str, str]]:
    """Per word, the ways to read it (one: as typed or corrected; several: a typo near two
    lexicon words); and the corrections made {said: read}. A word is kept as typed when the
    lexicon knows it (alone or inside a phrase) or it is a colour name or an inflected form;
    a common English word only as a colour's consonants (:func:`_corrected`)."""
    known, _ = _single_words()
    lex = lexicon()
    out: list[tuple[tuple[str, ...], ...]] = []
    corrections: dict[str, str] = {}
    for w in words:
        fixes: tuple[tuple[str, ...], ...] = ()
        if w in _phrase_words() and w not in lex.entries:  # "form" (of "form a tower") in "farthest form you"
            fixes = _common_corrected(w)
        elif not (w in known or w in lex.entries or colour_name_rgb(w) is not None or _stem(w) is not None):
            fixes = _corrected(w) if w.isalpha() else ()
        if len(fixes) == 1:
            corrections[w] = " ".join(fixes[0])
        out.append(fixes or ((w,),))
    return out, corrections


def _weak(typed: list[str], spelled: list[tuple[str, ...]]) -> set[int]:
    """Indices of the words corrected only where a phrase then has them: common English words
    and the words of a phrase ("form" of "form a tower")."""
    return {
        k
        for k, (t, ws) in enumerate(zip(typed, spelled))
        if ws != (t,) and (t in common_words() or t in _phrase_words()) and not set(ws) & set(COLOURS)
    }


def tokenize(text: str) -> Tokens:
    """The tokens of ``text`` (classes from the lexicon), its corrections and unknown words."""
    import itertools

    choices, corrections = _spelled(_normalised(text))
    typed = _normalised(text)
    ambiguous = [k for k, c in enumerate(choices) if len(c) > 1]
    first = _tokens([c[0] if len(c) == 1 else (typed[k],) for k, c in enumerate(choices)], typed, corrections)
    if not ambiguous:
        return first
    readings = []
    for combo in itertools.islice(itertools.product(*(choices[k] for k in ambiguous)), MAX_READINGS):
        pick = dict(zip(ambiguous, combo))
        fixed = {**corrections, **{typed[k]: " ".join(w) for k, w in pick.items()}}
        alt = _tokens([pick.get(k, c[0]) for k, c in enumerate(choices)], typed, fixed)
        slips = sum(_edit_kind(typed[k], "".join(w)) for k, w in pick.items())
        readings.append(Tokens(alt.tokens, alt.corrections, alt.unknown, (), slips))
    return Tokens(first.tokens, first.corrections, first.unknown, tuple(readings))


def _tokens(spelled: list[tuple[str, ...]], typed: list[str], corrections: dict[str, str]) -> Tokens:
    """The tokens of the words ``spelled`` (per word typed, the word(s) it is read as). A
    common English word read as a phrase's word stays as typed unless the phrase is read whole."""
    weak = _weak(typed, spelled)
    if not weak:
        return _tokens_of(spelled, typed, corrections)[0]

    def inside(toks: Tokens, spans: list[tuple[int, ...]]) -> set[int]:
        return {k for tok, span in zip(toks.tokens, spans) if len(span) > 1 or tok.cls == "filler" for k in span}

    as_typed = [(typed[k],) if k in weak else ws for k, ws in enumerate(spelled)]
    fixed = weak - inside(*_tokens_of(as_typed, typed, corrections))  # read as typed where a phrase has it
    tried = [ws if k in fixed else as_typed[k] for k, ws in enumerate(spelled)]
    fixed &= inside(*_tokens_of(tried, typed, corrections))
    spelled = [ws if k in fixed or k not in weak else (typed[k],) for k, ws in enumerate(spelled)]
    corrections = {t: c for t, c in corrections.items() if t not in {typed[k] for k in weak - fixed}}
    return _tokens_of(spelled, typed, corrections)[0]


def _tokens_of(
    spelled: list[tuple[str, ...]], typed: list[str], corrections: dict[str, str]
) -> tuple[Tokens, list[tuple[int, ...]]]:
    """The tokens of the words ``spelled``, matched against the lexicon, and per token the
    indices of the typed words it is made of."""
    lex = lexicon()
    words = [w for ws in spelled for w in ws]
    said = [t for t, ws in zip(typed, spelled) for _ in ws]
    origin = [k for k, ws in enumerate(spelled) for _ in ws]
    spans: list[tuple[int, ...]] = []
    out: list[Token] = []
    used: dict[str, str] = {}
    unknown: list[str] = []
    i = 0
    while i < len(words):
        n = 1
        found = _phrase(words, i)
        col = _colour(words, i) if found is None else None
        if found is not None:
            cls, n = found
            out.append(Token(cls, " ".join(words[i : i + n]), " ".join(dict.fromkeys(said[i : i + n]))))
        elif col is not None:
            n, name = col
            out.append(Token("thing" if name in lex.things else "colour", name, " ".join(said[i : i + n])))
        elif _stem(words[i]) is not None:
            stem = str(_stem(words[i]))
            if lex.entries[stem] == "noun" and out and out[-1].cls == "det" and out[-1].value == "the":
                # "the boxs", "the cubez": a block's name in the plural after "the" names all the blocks
                det, span = out.pop(), spans.pop()
                out.append(Token("all", f"the {words[i]}", f"{det.said} {said[i]}"))
                spans.append(span + (origin[i],))
                i += 1
                continue
            out.append(Token(lex.entries[stem], stem, said[i]))
        else:
            out.append(Token("unknown", words[i], said[i]))
            unknown.append(said[i])
        for s_ in said[i : i + n]:
            if s_ in corrections:
                used[s_] = corrections[s_]
        spans.append(tuple(dict.fromkeys(origin[i : i + n])))
        i += n
        if len(out) > 1 and out[-1].cls == "noun" and out[-2].cls == "all" and not _ends_in_noun(out[-2].value):
            # a quantifier and a block's name ("all four boxes", "every cuboid", "all the ones"): all the blocks
            noun, quantifier = out.pop(), out.pop()
            spans[-2:] = [spans[-2] + spans[-1]]
            out.append(Token("all", f"{quantifier.value} {noun.value}", f"{quantifier.said} {noun.said}"))
    return Tokens(tuple(out), used, tuple(dict.fromkeys(unknown))), spans
