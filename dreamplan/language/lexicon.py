"""The lexicon: every word and phrase the grammar reads, with its class (``lexicon.json``),
the four block colours (:data:`dreamplan.tasks.COLOURS`) and the named-colour tables the
other colour words come from (CSS names from webcolors, the xkcd colour survey's names
from ``xkcd_colours.json``). No other module lists words."""

from __future__ import annotations

import colorsys
import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from dreamplan.tasks import COLOURS

__all__ = [
    "Lexicon",
    "lexicon",
    "colour_name_rgb",
    "GROUND_MAX_HUE_DEG",
    "GROUND_MARGIN_DEG",
    "MIN_NAMED_SATURATION",
    "MIN_NAMED_VALUE",
]

GROUND_MAX_HUE_DEG = 35.0  #: a colour word farther than this in hue from every block names none of them [deg]
GROUND_MARGIN_DEG = 20.0  #: two blocks this close in hue distance to a colour word: the word is ambiguous [deg]
MIN_NAMED_SATURATION = 0.35  #: paler colour words (white, grey, beige, azure) name none of the blocks
MIN_NAMED_VALUE = 0.25  #: darker colour words (black) name none of the blocks


@dataclass(frozen=True)
class Lexicon:
    """``entries``: word or phrase (words separated by one space) -> class (a grammar
    terminal, or ``act:<speech act>``); ``longest``: the most words of any entry;
    ``things``: colour names that are also things (they name a block only before a
    block's name); ``min_abbreviation``: the fewest letters of a shortened colour word;
    ``sets``: named word sets the verdict reads ("other_basic_colours", "position_words",
    "distance_words"); ``values``: what an entry of a class with values means (a property
    word or phrase -> the property: "on the far left" -> "side_left"); ``spellings``: a
    word typed without its apostrophe -> the word ("dont" -> "don't"); ``numbers``: a
    digit -> its number word ("3" -> "three")."""

    entries: dict[str, str]
    longest: int
    things: frozenset[str]
    min_abbreviation: int
    sets: dict[str, frozenset[str]]
    values: dict[str, str]
    spellings: dict[str, str]
    numbers: dict[str, str]

    @property
    def classes(self) -> frozenset[str]:
        """Every token class: the lexicon's, ``colour``, ``thing`` (a colour name that is also a
        thing) and ``unknown``."""
        return frozenset(self.entries.values()) | {"colour", "thing", "unknown"}

    def words_of(self, cls: str) -> frozenset[str]:
        """The single words (not phrases) of one class."""
        return frozenset(w for w, c in self.entries.items() if c == cls and " " not in w)

    def property_words(self) -> frozenset[str]:
        """The words that pick a block by where it is or its warmth: the single words of the
        ``property`` class ("leftmost", "warm") and the words of its phrases that no other
        entry has ("left" and "far" of "on the far left"; not "on" or "the")."""
        others = {w for w, c in self.entries.items() if c != "property" and " " not in w}
        inside = {x for w, c in self.entries.items() if c == "property" and " " in w for x in w.split(" ")}
        return self.words_of("property") | frozenset(x for x in inside if x.isalpha() and x not in others)


@lru_cache(maxsize=1)
def lexicon() -> Lexicon:
    """The lexicon of ``lexicon.json`` with the block colours (class ``colour``)."""
    doc = json.loads(resources.files("dreamplan.language").joinpath("lexicon.json").read_text(encoding="utf-8"))
    entries: dict[str, str] = {}
    values: dict[str, str] = {}
    for cls, spec in doc["classes"].items():
        for w in spec["words"]:
            entries.setdefault(w, cls)
        values.update(spec.get("values", {}))
    for act, words in doc["acts"].items():
        if act != "about":
            for w in words:
                entries.setdefault(w, "act:" + act)
    for c in COLOURS:
        entries[c] = "colour"
    sets = {k: frozenset(v["words"]) for k, v in doc["sets"].items() if k != "about"}
    return Lexicon(
        entries,
        max(len(w.split(" ")) for w in entries),
        frozenset(doc["thing_colours"]["words"]),
        int(doc["abbreviations"]["min_letters"]),
        sets,
        values,
        dict(doc["spellings"]["words"]),
        dict(doc["numbers"]["words"]),
    )


@lru_cache(maxsize=1)
def _css_names() -> dict[str, tuple[int, int, int]]:
    """CSS3 colour names (webcolors) -> RGB (0-255)."""
    import webcolors

    return {n: tuple(webcolors.name_to_rgb(n, spec=webcolors.CSS3)) for n in webcolors.names(webcolors.CSS3)}


@lru_cache(maxsize=1)
def _xkcd_names() -> dict[str, tuple[int, int, int]]:
    """The xkcd colour survey's 949 names (what people called colours; CC0, file
    ``xkcd_colours.json``) -> RGB (0-255), names without spaces or hyphens."""
    doc = json.loads(resources.files("dreamplan.language").joinpath("xkcd_colours.json").read_text())
    return {
        n.replace(" ", "").replace("-", "").replace("'", ""): tuple(int(h[i : i + 2], 16) for i in (1, 3, 5))
        for n, h in doc["colours"].items()
    }


@lru_cache(maxsize=8192)
def colour_name_rgb(word: str) -> tuple[int, int, int] | None:
    """The RGB (0-255) of a colour name ("crimson", "sky blue", "scarlet"), or None: the
    CSS3 table's colour where it names a vivid one, else the xkcd survey's (where the
    CSS colour is pale or dark, "azure", or the name is not in CSS, "scarlet", "cobalt"),
    else the CSS colour."""
    key = word.replace(" ", "").replace("-", "").replace("'", "").lower()
    css = _css_names().get(key)
    if css is not None:
        h, s, v = colorsys.rgb_to_hsv(*(c / 255.0 for c in css))
        if s >= MIN_NAMED_SATURATION and v >= MIN_NAMED_VALUE:
            return css
    return _xkcd_names().get(key, css)
