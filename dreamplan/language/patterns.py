"""Regular-expression pieces shared by the passes that rewrite an instruction before it
is parsed (:mod:`~dreamplan.language.repairs`, :mod:`~dreamplan.language.constraints`,
:mod:`~dreamplan.language.chains`): one block colour, a block's name after it, an "on"
relation. Each matches in one way only (no nested repeats): the passes run on any
text a person types."""

from __future__ import annotations

from dreamplan.tasks import COLOURS

__all__ = ["COLOUR_RE", "NAME_RE", "REL_RE"]

COLOUR_RE = "(?:" + "|".join(COLOURS) + ")"  #: one of the four block colours, as a word
#: a block's name after its colour, optional ("red block", "red cubes", "red one")
NAME_RE = r"(?:\s+(?:block|cube|one|box|brick|piece|cuboid|blok|thing|guy|thingy)s?)?"
#: the relations that put a block on another
REL_RE = r"(?:on\s+top\s+of|onto|on|atop|upon)"
