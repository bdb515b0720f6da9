"""The verdict on a plan: may the robot act on this instruction in this scene?

Made from the instruction and the first observation only (no ground truth):
:func:`decide` combines the parse of the instruction
(:func:`dreamplan.language.meaning.read`: the verdict reads only the meaning), what the camera sees in the
first observation (:mod:`dreamplan.perception.blocks`: which blocks are there, their
colours and image positions) and the model's pick / place distributions
(:meth:`ImaginedPlan.role_probabilities`) into a :class:`Verdict`:

``ok``           one reading, or one far more probable than any other: execute it;
``ambiguous``    more than one reading is plausible: ask which;
``impossible``   the reading exists but cannot be done (the same block twice, a block
                 or property that is not in the scene);
``unsupported``  something other than stacking one block on another;
``unknown``      words that cannot be interpreted (named);
``unfamiliar``   the first observation looks unlike training (scene problems passed
                 in by the caller; the detector lives elsewhere).

Colour words beyond the four are grounded in the image: the word's RGB from the CSS
colour table (webcolors), against the hue of each block the camera sees; the nearest
block within ``GROUND_MAX_HUE_DEG`` wins, two blocks within ``GROUND_MARGIN_DEG`` of
each other make the word ambiguous, none makes it impossible. Basic colour terms of
other categories ("purple", "orange", "brown", ...) never name one of these blocks; a
colour said with a block colour last ("olive green") is a shade of that block's
colour; between two blocks whose HSV hues are farther apart than they look (yellow
and green), a word is placed by perceptual hue (:func:`ground_colour`).

Tasks of several placements ("put red on blue, then green on red", towers, two
stacks; :attr:`Meaning.then`): every reading is a sequence of placements, each checked
against the arrangement the camera sees in the first observation
(:func:`seen_arrangement`) with :func:`dreamplan.tasks.sequence_problems`; a reading
that cannot be done in order is dropped, and with none left the verdict is
``impossible`` with the problem as its reason. A single placement gets the same check,
so "put blue on green" while red stands on blue is refused; in a flat scene no block
is ever seen standing on another (a margin of half a block), so nothing changes there.

The model is a second reader of what the grammar read in the model's own wording:
where it knew every word and its plan's first placement is not the reading's, the
verdict is ``ambiguous`` and says so (:func:`_second_reader`), never ``ok``.

Each alternative carries its own plan: the model reads the instruction as said (with
grounded colour words put in) when it can; when that plan does not carry out the
alternative's reading (:func:`carries_out`: its releases make the reading's placements,
in order), or for every further alternative, the plan is made from the templated
sentence of the reading (:func:`canonical_sequence`; for one placement
:func:`canonical_instruction`), which the model reads reliably.

Probabilities. A role named by colour leaves one candidate; a role named by a
property ("the leftmost cube", "the other warm one") is weighted by the model's
distribution for that role raised to ``1 / temperature``; a role left open ("the
block", "it") is uniform over the blocks it may be. The product over both roles,
normalised over the readings, is the probability of each reading. The temperature
and the ``ok`` threshold are fitted on validation-split commands
(``verdict_calibration.json`` beside this module, with the command that fitted it).
"""

from __future__ import annotations

import colorsys
import json
import re
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dreamplan.language.generator import WARM
from dreamplan.language.lexicon import (
    GROUND_MARGIN_DEG,
    GROUND_MAX_HUE_DEG,
    MIN_NAMED_SATURATION,
    MIN_NAMED_VALUE,
    colour_name_rgb,
    lexicon,
)
from dreamplan.language.meaning import Meaning, Reference, canonical_sequence, read
from dreamplan.perception.blocks import ABOVE_TABLE_M, MIN_PIXELS, colour_masks, locate_blocks
from dreamplan.perception.hues import between_blocks
from dreamplan.planner.planner import InstructionError
from dreamplan.tasks import BLOCK_SIZE, COLOURS, Task, sequence_problems, supports

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.planner.planner import ImaginedPlan, Planner
    from dreamplan.sim.camera import CameraModel, Observation

__all__ = [
    "VERDICT_KINDS",
    "Alternative",
    "Verdict",
    "Calibration",
    "Context",
    "decide",
    "ground_colour",
    "seen_colours",
    "seen_arrangement",
    "readings",
    "sequence_readings",
    "reading_probabilities",
    "carries_out",
    "CALIBRATION_FILE",
    "POSITION_WORDS",
    "MAX_ALTERNATIVES",
    "OTHER_BASIC",
    "STACKED_MIN_RISE_M",
    "STACKED_MAX_OFFSET_M",
]

VERDICT_KINDS = ("ok", "ambiguous", "impossible", "unsupported", "unknown", "unfamiliar")
MAX_ALTERNATIVES = 4  #: at most this many readings are offered
MIN_ALTERNATIVE_P = 0.01  #: readings less probable than this are not offered
CALIBRATION_FILE = Path(__file__).with_name("verdict_calibration.json")
#: basic colour terms (Berlin and Kay) other than the blocks' four: they never name one of the blocks
OTHER_BASIC = lexicon().sets["other_basic_colours"]
#: words that pick a block by where it is (the model's distribution weighs what the camera leaves)
POSITION_WORDS = lexicon().sets["position_words"]
_DISTANCE_WORDS = lexicon().sets["distance_words"]
_SIDE = 0.03  #: image-width fraction: blocks this close to the extreme all count as "the leftmost"
_NEAR = 0.02  #: [m]: blocks this close to the nearest distance all count as "the nearest"
#: a block counts as standing on another only when its top face is seen at least this much higher than the
#: top of a block on the table [m] (half a block: a flat scene's blocks never come near)
STACKED_MIN_RISE_M = 0.5 * BLOCK_SIZE
#: a raised block stands on the block one storey lower whose seen centre is within this of its own [m]
#: (a partly hidden block's centre is seen up to about half a block off; blocks on the table stand
#: at least 8.5 cm apart)
STACKED_MAX_OFFSET_M = 1.5 * BLOCK_SIZE


@dataclass(frozen=True)
class Calibration:
    """Fitted constants: ``temperature`` divides the log of the model's role
    probabilities; a verdict with several readings is ``ok`` when the top one has
    probability >= ``ok_threshold``. ``command``: how they were fitted."""

    temperature: float = 1.0
    ok_threshold: float = 0.99  # as fitted (verdict_calibration.json), should the file be missing
    command: str = ""

    @classmethod
    def load(cls, path: Path | None = None) -> "Calibration":
        p = Path(path) if path is not None else CALIBRATION_FILE
        if not p.is_file():
            return cls()
        doc = json.loads(p.read_text())
        return cls(float(doc["temperature"]), float(doc["ok_threshold"]), str(doc.get("command", "")))


@lru_cache(maxsize=1)
def _default_calibration() -> Calibration:
    return Calibration.load()


def carries_out(plan: "ImaginedPlan | None", placements: "tuple[tuple[str, str], ...] | list[tuple[str, str]]") -> bool:
    """``plan`` makes exactly ``placements`` ((pick, place) pairs), in order: its
    releases put those blocks there (:meth:`ImaginedPlan.placements`), it grasps the
    first pick first and releases last on the last place."""
    if plan is None or not placements:
        return False
    want = [tuple(x) for x in placements]
    return [tuple(x) for x in plan.placements()] == want and tuple(plan.implied_goal()) == (want[0][0], want[-1][1])


@dataclass(frozen=True)
class Alternative:
    """One reading: put ``pick`` on ``place`` (then, for a task of several placements,
    each (pick, place) of ``then`` in order), its probability, the instruction the
    model planned it from and that plan (None when no model was asked)."""

    pick: str
    place: str
    probability: float
    instruction: str = ""
    plan: "ImaginedPlan | None" = field(default=None, repr=False)
    then: tuple[tuple[str, str], ...] = ()

    @property
    def placements(self) -> tuple[tuple[str, str], ...]:
        """Every placement of the reading, in order: ``((pick, place), *then)``."""
        return ((self.pick, self.place), *self.then)

    @property
    def carried_out(self) -> bool:
        """The plan makes the reading's placements, in order (:func:`carries_out`)."""
        return carries_out(self.plan, self.placements)

    def describe(self) -> str:
        """ "red on blue, then green on red"."""
        return ", then ".join(f"{p} on {q}" for p, q in self.placements)

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "pick": self.pick,
            "place": self.place,
            "placements": [{"pick": p, "place": q} for p, q in self.placements],
            "probability": round(self.probability, 4),
            "instruction": self.instruction,
        }
        if self.plan is not None:
            d["plan"] = self.plan.as_dict()["plan"]
            d["carried_out"] = self.carried_out
        return d


@dataclass(frozen=True)
class Verdict:
    """What the planner makes of an instruction in a scene: ``kind`` (one of
    ``VERDICT_KINDS``), a human-readable ``reason``, the ``alternatives`` (most
    probable first; for ``ok`` the first is what is executed), the ``parse``, how
    colour words were grounded {word: colour}, typo corrections {said: read}, unknown
    words and the scene problems it was given."""

    kind: str
    reason: str
    alternatives: tuple[Alternative, ...] = ()
    parse: Meaning | None = None
    grounding: dict[str, str] = field(default_factory=dict)
    corrections: dict[str, str] = field(default_factory=dict)
    unknown_words: tuple[str, ...] = ()
    scene_problems: tuple[str, ...] = ()
    latency_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.kind == "ok"

    @property
    def best(self) -> Alternative | None:
        return self.alternatives[0] if self.alternatives else None

    def as_dict(self) -> dict[str, Any]:
        """The verdict as JSON. For a verdict other than ok, each alternative's placements
        are ``reading_not_executed``: a reading offered to choose, never what runs."""
        alts = [a.as_dict() for a in self.alternatives]
        if not self.ok:
            alts = [{("reading_not_executed" if k == "placements" else k): v for k, v in a.items()} for a in alts]
        return {
            "kind": self.kind,
            "reason": self.reason,
            "alternatives": alts,
            "grounding": dict(self.grounding),
            "corrections": dict(self.corrections),
            "unknown_words": list(self.unknown_words),
            "scene_problems": list(self.scene_problems),
            "parse": None if self.parse is None else self.parse.as_dict(),
            "latency_ms": round(self.latency_s * 1000, 3),
        }


# -- what the camera sees ----------------------------------------------------------------
@dataclass(frozen=True)
class _Seen:
    """A block the camera sees: mean colour (RGB 0-255), hue [deg], image x (0 left .. 1
    right), distance from the robot's base [m] (None without a camera model)."""

    rgb: tuple[float, float, float]
    hue_deg: float
    image_x: float
    distance: float | None


def _look(obs: "Observation", camera: "CameraModel | None") -> tuple[np.ndarray | None, dict[str, np.ndarray]]:
    """(the back-projected depth (H, W, 3) [m] or None without a calibration, the colour
    masks (H, W) bool of the pixels standing out of the table): computed once per verdict
    for both what the camera sees and how the blocks stand."""
    points = camera.backproject(obs.depth) if camera is not None else None
    return points, colour_masks(obs.rgb, above=None if points is None else points[..., 2] > ABOVE_TABLE_M)


def seen_colours(
    obs: "Observation", camera: "CameraModel | None" = None, distances: bool = True, look: tuple[Any, ...] | None = None
) -> dict[str, _Seen]:
    """The blocks the camera sees in ``obs``, by colour (those it does not see are absent).

    With the camera's calibration, only pixels standing out of the table plane count
    (as :func:`dreamplan.perception.blocks.locate_blocks` does): a table of a block's
    colour would otherwise make that block as wide as the table. ``distances``: also
    each block's distance from the robot (with a calibration); ``look``: :func:`_look` of
    ``obs`` and ``camera`` where the caller has it."""
    points, masks = look if look is not None else _look(obs, camera)
    out: dict[str, _Seen] = {}
    w = obs.rgb.shape[1]
    for c in COLOURS:
        rows, cols = np.nonzero(masks[c])  # one pass over the image per colour; the rest on its pixels only
        if len(rows) < MIN_PIXELS:
            continue
        rgb = obs.rgb[rows, cols].astype(np.float64).mean(0)
        h, _, _ = colorsys.rgb_to_hsv(*(rgb / 255.0))
        dist = None
        if points is not None and distances:  # the centre of the block's visible points, as perception.blocks does
            pts = points[rows, cols]
            dist = float(np.hypot(pts[:, 0].mean(), pts[:, 1].mean()))
        out[c] = _Seen(tuple(float(v) for v in rgb), 360.0 * h, float((cols.mean() + 0.5) / w), dist)
    return out


def seen_arrangement(
    obs: "Observation", camera: "CameraModel | None" = None, look: tuple[Any, ...] | None = None
) -> dict[str, str | None]:
    """{block: the block it is seen standing on, or None} for the blocks the camera sees
    in ``obs`` (:func:`dreamplan.perception.blocks.locate_blocks`, then
    :func:`dreamplan.tasks.supports`), with a margin: a block counts as standing on
    another only when its top face is also seen at least ``STACKED_MIN_RISE_M`` above
    the top of a block on the table. ``camera``: the calibration (default: the
    observation's own, ``obs.camera``); without one, every block counts as on the table
    (empty result). ``look``: :func:`_look` of ``obs`` with that calibration, where the
    caller has it."""
    cam = camera if camera is not None else getattr(obs, "camera", None)
    if cam is None:
        return {}
    points, masks = look if look is not None and look[0] is not None else (None, None)
    sightings = {c: s for c, s in locate_blocks(obs, cam, points=points, masks=masks).items() if s is not None}
    below = supports({c: s.position for c, s in sightings.items()})
    out: dict[str, str | None] = {}
    for c, b in below.items():
        raised = sightings[c].top_z >= BLOCK_SIZE + STACKED_MIN_RISE_M
        if raised and b is None:
            # a block under another is seen only in part (its top face hidden), so its centre can be off by
            # more than supports() allows; a raised block stands on the block one storey lower beside it
            lower = [
                (float(np.hypot(*(sightings[o].position[:2] - sightings[c].position[:2]))), o)
                for o in sightings
                if o != c and abs(sightings[c].top_z - sightings[o].top_z - BLOCK_SIZE) < 0.4 * BLOCK_SIZE
            ]
            near = sorted(x for x in lower if x[0] < STACKED_MAX_OFFSET_M)
            b = near[0][1] if near else None
        out[c] = b if raised else None
    return out


def _arrangement_text(below: dict[str, str | None]) -> str:
    pairs = [f"{c} on {b}" for c, b in below.items() if b is not None]
    return ", ".join(pairs)


def _hue_gap(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def ground_colour(word: str, seen: dict[str, _Seen]) -> tuple[list[str], str]:
    """The blocks a colour word can name in this scene, and why (empty list: none).
    One of the four block colours names itself when the camera sees it; a colour said
    with one of them last ("olive green", "sky blue", "dark green") is a shade of that
    one, whatever its hue, and names two blocks when its first part says another block's
    colour ("yellowish green", "blue green"); any other colour word goes by its hue."""
    w = word.lower().replace(" ", "")
    if w in COLOURS:
        return ([w], "") if w in seen else ([], f"the camera sees no {w} block")
    if w in OTHER_BASIC or any(w.endswith(b) for b in OTHER_BASIC):  # "hotpink", "darkorange"
        return [], f"there is no {word} block; the blocks are {_listing(seen)}"
    rgb = colour_name_rgb(w)
    if rgb is None:
        return [], f"'{word}' is not a colour the planner knows"
    head = next((c for c in COLOURS if w.endswith(c) and len(w) > len(c)), None)
    if head is not None:
        named = [c for c in COLOURS if c == head or _says(w[: -len(head)], c)]
        visible = [c for c in named if c in seen]
        if not visible:
            return [], f"the camera sees no {' or '.join(named)} block"
        if len(visible) > 1:
            return visible, f"{word} names the colours of two blocks: between the {' and the '.join(visible)} blocks"
        return visible, f"{word} is a shade of {visible[0]}"
    h, s, v = colorsys.rgb_to_hsv(*(np.asarray(rgb, float) / 255.0))
    if s < MIN_NAMED_SATURATION or v < MIN_NAMED_VALUE:
        return [], f"{word} (RGB {tuple(rgb)}) is not the colour of any block; the blocks are {_listing(seen)}"
    hue = 360.0 * h
    between = _perceived(word, rgb, hue, seen)
    if between is not None:
        return between
    gaps = sorted((_hue_gap(hue, b.hue_deg), c) for c, b in seen.items())
    if not gaps or gaps[0][0] > GROUND_MAX_HUE_DEG:
        return [], f"no block looks {word}; the blocks are {_listing(seen)}"
    close = [c for g, c in gaps if g <= GROUND_MAX_HUE_DEG and g - gaps[0][0] < GROUND_MARGIN_DEG]
    if len(close) > 1:
        return close, f"{word} is between the {' and the '.join(close)} blocks"
    return [gaps[0][1]], f"{word} is nearest the {gaps[0][1]} block the camera sees"


def _says(part: str, colour: str) -> bool:
    """Whether ``part`` of a colour word says ``colour`` ("yellowish", "greeny", "bluish":
    a final e dropped before -ish)."""
    return colour in part or (colour.endswith("e") and colour[:-1] + "i" in part)


def _perceived(
    word: str, rgb: tuple[int, int, int], hue: float, seen: dict[str, _Seen]
) -> tuple[list[str], str] | None:
    """Between two blocks that HSV hue draws farther apart than they look (yellow and
    green), the word placed by perceptual hue (:func:`dreamplan.perception.hues.between_blocks`);
    None elsewhere. A block out of view takes part with its nominal colour, so a word
    that looks like it ("moss" with the green block hidden) names no block rather than
    the one beside it."""
    got = between_blocks(rgb, hue, {c: (b.hue_deg, b.rgb) for c, b in seen.items()})
    if got is None:
        return None
    hidden = [c for c in got if c not in seen]
    if hidden:
        return [], f"{word} looks like the {' or the '.join(got)} block, and the camera sees no {hidden[0]} block"
    if len(got) > 1:
        return list(got), f"{word} is between the {' and the '.join(got)} blocks"
    return [got[0]], f"{word} is nearest the {got[0]} block the camera sees"


def _listing(seen: dict[str, Any]) -> str:
    cs = [c for c in COLOURS if c in seen]
    return ", ".join(cs) if cs else "none (the camera sees no block)"


# -- readings ------------------------------------------------------------------------------
def _positional(prop: str, cands: list[str], seen: dict[str, _Seen]) -> list[str]:
    """The candidates a position word leaves, as the camera sees them (with a margin:
    blocks nearly as far left as the leftmost all remain)."""
    xs = {c: seen[c].image_x for c in cands if c in seen}
    ds = {c: seen[c].distance for c in cands if c in seen and seen[c].distance is not None}
    if prop in ("leftmost", "side_left") and xs:
        lo = min(xs.values())
        return [c for c in cands if c in xs and xs[c] <= lo + _SIDE]
    if prop in ("rightmost", "side_right") and xs:
        hi = max(xs.values())
        return [c for c in cands if c in xs and xs[c] >= hi - _SIDE]
    if prop in ("nearest", "closest", "closer", "nearer") and len(ds) == len(cands) and ds:
        lo = min(ds.values())
        return [c for c in cands if ds[c] <= lo + _NEAR]
    if prop in ("farthest", "furthest", "farther") and len(ds) == len(cands) and ds:
        hi = max(ds.values())
        return [c for c in cands if ds[c] >= hi - _NEAR]
    return cands


def _candidates(
    ref: Reference, seen: dict[str, _Seen], grounding: dict[str, str], other: list[str] | None, positional: bool = True
) -> tuple[list[str], str]:
    """Blocks a reference may mean, and a reason when it can mean none."""
    visible = [c for c in COLOURS if c in seen]
    why = ""
    if ref.colour_words:
        cands: list[str] = []
        for word in ref.colour_words:
            got, note = ground_colour(word, seen)
            if word not in COLOURS and len(got) == 1:
                grounding[word] = got[0]
            if not got:
                why = note
            cands += [c for c in got if c not in cands]
        if not cands:
            return [], why
    else:
        cands = list(visible)
    props = set(ref.properties)
    if other and len(other) == 1 and not ref.colour_words and props:
        # a block named by a property for the place role is one of the blocks other than
        # the one being moved ("the cube on the far right" of the others)
        cands = [c for c in cands if c != other[0]]
    if "warm" in props:  # the lexicon's value of "warm", "warmer"
        cands = [c for c in cands if c in WARM]
    if "cool" in props:  # the lexicon's value of "cool", "cooler", "cold"
        cands = [c for c in cands if c not in WARM]
    for p in sorted(props) if positional else ():
        cands = _positional(p, cands, seen)
    excl = set()
    for word in ref.exclude:
        got, _ = ground_colour(word, seen)
        excl |= set(got)
    cands = [c for c in cands if c not in excl]
    if not cands and not why:
        why = f"no block in the scene is '{ref.text}'"
    return cands, why


def _described_alike(pick: Reference, place: Reference) -> str:
    """Why both roles name the same block, word for word ("the leftmost block on the
    leftmost block": the same position words, no colour), or "": the place is then not
    read as the leftmost of the blocks left over. (Said differently, "the farthest cube
    on the cube farthest from you", the place is: the training commands speak so.)"""
    if (
        pick.properties
        and pick.properties == place.properties
        and not pick.colour_words
        and not place.colour_words
        and not pick.previous
        and not place.previous
        and pick.text.lower().split() == place.text.lower().split()
    ):
        return f"'{pick.text}' names both blocks: a block cannot be stacked on itself"
    return ""


def readings(
    parse: Meaning, seen: dict[str, _Seen], positional: bool = True
) -> tuple[list[tuple[str, str]], str, dict[str, str]]:
    """Every (pick, place) the parse allows in this scene, a reason when there is
    none, and the colour words grounded {word: colour}. ``positional``: let the
    camera's view narrow "leftmost", "nearest", ... (False: only colour, warmth and
    "other" do; the model's distribution decides the rest)."""
    grounding: dict[str, str] = {}
    assert parse.pick is not None and parse.place is not None
    same = _described_alike(parse.pick, parse.place)
    if same:
        return [], same, grounding
    picks, why = _candidates(parse.pick, seen, grounding, None, positional)
    if not picks:
        return [], why, grounding
    out: list[tuple[str, str]] = []
    for p in picks:  # the place's candidates depend on which block is moved
        places, why_p = _candidates(parse.place, seen, grounding, [p], positional)
        why = why or why_p
        out += [(p, q) for q in places if p != q]
    if not out and why and not (len(picks) == 1 and parse.place.colour_words == (picks[0],)):
        return [], why, grounding
    if parse.both_orders:
        out += [(q, p) for p, q in out if (q, p) not in out]
    if not out:
        same = picks[0] if len(picks) == 1 else None
        return (
            [],
            (
                f"both blocks are the {same} block: a block cannot be stacked on itself"
                if same
                else "no two different blocks fit the instruction"
            ),
            grounding,
        )
    return out, "", grounding


def sequence_readings(
    parse: Meaning, seen: dict[str, _Seen], positional: bool = True
) -> tuple[list[tuple[tuple[str, str], ...]], str, dict[str, str]]:
    """Every reading of the parse's placements in this scene (a tuple of (pick, place)
    per reading, in order; one pair for a single placement, the readings of
    :func:`readings`), a reason when there is none, and the colour words grounded. A
    reference to the block placed just before (``Reference.previous``: "put green on
    it", a tower's next storey) is that reading's previous pick."""
    firsts, why, grounding = readings(parse, seen, positional)
    out: list[tuple[tuple[str, str], ...]] = [((p, q),) for p, q in firsts]
    if not parse.then or not out:
        return out, (f"placement 1: {why}" if why and parse.then else why), grounding
    for k, (pick_ref, place_ref) in enumerate(parse.then, 2):
        nxt: list[tuple[tuple[str, str], ...]] = []
        why = ""
        same = _described_alike(pick_ref, place_ref)
        if same:
            return [], f"placement {k}: {same}", grounding
        for r in out:
            prev = r[-1][0]
            if pick_ref.previous:
                picks = [prev]
            else:
                picks, why_p = _candidates(pick_ref, seen, grounding, None, positional)
                why = why or why_p
            for p in picks:
                if place_ref.previous:
                    places = [prev]
                else:
                    places, why_q = _candidates(place_ref, seen, grounding, [p], positional)
                    why = why or why_q
                same = [q for q in places if q == p]
                if same and not why:
                    why = f"both blocks are the {p} block: a block cannot be stacked on itself"
                nxt += [r + ((p, q),) for q in places if q != p]
        if not nxt:
            return [], f"placement {k}: {why or 'no two different blocks fit it'}", grounding
        out = nxt
    return out, "", grounding


def _describe(reading: tuple[tuple[str, str], ...]) -> str:
    return ", then ".join(f"{p} on {q}" for p, q in reading)


def _infeasible(
    options: list[tuple[tuple[str, str], ...]], problems: list[list[str]], below: dict[str, str | None]
) -> str:
    """Why no reading can be done from the arrangement the camera sees."""
    seen_txt = _arrangement_text(below)
    tail = f" (the camera sees {seen_txt})" if seen_txt else ""

    def one(reading: tuple[tuple[str, str], ...], probs: list[str]) -> str:
        text = probs[0]
        if len(reading) == 1 and ": " in text:  # "placement 1 (blue on green): ..." said as "blue on green: ..."
            return f"{_describe(reading)}: {text.split(': ', 1)[1]}"
        return text if len(reading) == 1 else f"{_describe(reading)}: {text}"

    if len(options) == 1:
        return (problems[0][0] if len(options[0]) > 1 else one(options[0], problems[0])) + tail
    listed = "; ".join(one(r, pr) for r, pr in list(zip(options, problems))[:MAX_ALTERNATIVES])
    more = f"; and {len(options) - MAX_ALTERNATIVES} more" if len(options) > MAX_ALTERNATIVES else ""
    return f"none of the {len(options)} readings can be done in this scene: {listed}{more}" + tail


# -- the verdict ---------------------------------------------------------------------------
def _weights(ref: Reference, dist: dict[str, float], temperature: float) -> dict[str, float]:
    """Per block, the weight a role's reference gives it: uniform over the blocks it
    may still be. A reference by position ("leftmost", "the one farthest from you")
    has been narrowed by the camera with a margin (``_SIDE``, ``_NEAR``); the blocks
    left within it are a near-tie that a person asks about, and that the model never
    saw (the generator says "farthest" only with 4 cm to spare): the model's
    distribution (``dist``, tempered) once settled them, and put yellow 2.6 mm nearer
    than blue at p = 0.993 (seed 3). ``dist`` and ``temperature`` are kept for the
    calibration record (``benchmarks/fit_verdict.py``), which weighs readings without
    the camera's narrowing."""
    return dict.fromkeys(COLOURS, 1.0)


def reading_probabilities(
    parse: Meaning,
    options: list[tuple[str, str]],
    pick_d: dict[str, float],
    place_d: dict[str, float],
    temperature: float,
) -> np.ndarray:
    """Probability (len(options),) of each reading: per role the model's tempered
    distribution where the role is named by a property, uniform otherwise; the
    product, normalised over ``options``."""
    assert parse.pick is not None and parse.place is not None
    wp = _weights(parse.pick, pick_d, temperature)
    wq = _weights(parse.place, place_d, temperature)
    scores = np.array([wp[p] * wq[q] for p, q in options], dtype=np.float64)
    return scores / scores.sum()


def _substituted(text: str, grounding: dict[str, str], parse: Meaning) -> str:
    """The instruction with each grounded colour word replaced by its block's colour."""
    out = text
    for word, colour in grounding.items():
        pattern = r"[\s-]?".join(re.escape(ch) for ch in word)  # "skyblue" matches "sky blue", "sky-blue"
        out = re.sub(rf"(?i)\b{pattern}\b", colour, out)
    return out


@dataclass(frozen=True)
class Context:
    """What else :func:`decide` may be told: ``obs0``, the first observation of the episode
    when deciding mid-episode (None: the observation decided on is the first); ``restart``:
    the model plans again from the current observation (:meth:`Planner.imagine`);
    ``calibration``: the verdict's thresholds (None: ``verdict_calibration.json``)."""

    obs0: "Observation | None" = None
    restart: bool = False
    calibration: Calibration | None = None


def decide(
    planner: "Planner | None",
    obs: "Observation",
    instruction: str,
    *,
    camera: "CameraModel | None" = None,
    scene_problems: tuple[str, ...] | list[str] = (),
    images: bool = True,
    plan_all: bool = True,
    context: Context | None = None,
) -> Verdict:
    """The verdict on ``instruction`` given the observation ``obs`` (and, mid-episode, the
    first observation and the calibration in ``context``: :class:`Context`). ``planner``:
    the model whose plans the alternatives carry (None: no plans, the verdict from
    language and perception alone); ``camera``: the calibration used
    for "nearest"/"farthest" (optional); ``scene_problems``: reasons the scene looks
    unfamiliar (non-empty: kind ``unfamiliar`` unless a stronger verdict applies);
    ``images``: decode imagined images in the plans; ``plan_all``: plan every
    alternative (False: only the first). The arrangement the blocks start in is read
    from the first observation with ``camera`` (default: the observation's own calibration,
    ``obs.camera``; none: every block on the table)."""
    t0 = time.perf_counter()
    ctx = context or Context()
    obs0, restart = ctx.obs0, ctx.restart
    cal = ctx.calibration or _default_calibration()
    first = obs0 if obs0 is not None else obs
    parse = read(instruction)  # the meaning: all the verdict knows of the sentence
    base = dict(
        parse=parse,
        corrections=dict(parse.corrections),
        unknown_words=tuple(parse.unknown_words),
        scene_problems=tuple(scene_problems),
    )
    if parse.refused:
        return Verdict(parse.kind, parse.reason, latency_s=time.perf_counter() - t0, **base)
    props = {w for a, b in parse.placements for w in (*a.properties, *b.properties)}
    # the blocks as seen standing out of the table (with the calibration), distances only when a word needs them
    cam = camera if camera is not None else getattr(first, "camera", None)
    look = _look(first, cam)  # the image's block pixels, found once for what is seen and how blocks stand
    seen = seen_colours(first, cam, distances=bool(props & _DISTANCE_WORDS), look=look)
    all_options, why, grounding = sequence_readings(parse, seen)
    if not all_options:
        if scene_problems:  # "the camera sees no red block" may be the camera's doing: say what looked wrong
            why += "; the scene also looks unlike the training scenes: " + "; ".join(scene_problems)
        return Verdict("impossible", why, grounding=grounding, latency_s=time.perf_counter() - t0, **base)
    # a reading must be possible from the arrangement the camera sees (a block under another cannot be
    # picked up, a block with another on it cannot take one more; later placements in order)
    below = seen_arrangement(first, camera, look=look if cam is not None else None)
    options, problems = [], []
    for r in all_options:
        pr = sequence_problems(Task.of(*r), below)
        if pr:
            problems.append(pr)
        else:
            options.append(r)
    if not options:
        return Verdict(
            "impossible",
            _infeasible(all_options, problems, below),
            grounding=grounding,
            latency_s=time.perf_counter() - t0,
            **base,
        )
    # the model reads the instruction as said (grounded colour words put in) where it can
    raw_plan = None
    said = _substituted(instruction, grounding, parse) if grounding else instruction
    if planner is not None and (parse.model_readable or grounding) and not parse.both_orders:
        try:
            raw_plan = planner.imagine(obs, said, obs0=obs0, images=images, restart=restart)
        except InstructionError:
            raw_plan = None
    pick_d, place_d = raw_plan.role_probabilities() if raw_plan is not None else ({}, {})
    probs = reading_probabilities(parse, [r[0] for r in options], pick_d, place_d, cal.temperature)
    order = sorted(range(len(options)), key=lambda i: (-probs[i], i))
    ranked = [(options[i], float(probs[i])) for i in order]
    offered = [r for r in ranked if r[1] >= MIN_ALTERNATIVE_P][:MAX_ALTERNATIVES] or ranked[:1]
    alts = []
    for k, (reading, pr) in enumerate(offered):
        plan, text = None, canonical_sequence(reading)
        if planner is not None and (plan_all or k == 0):
            if raw_plan is not None and carries_out(raw_plan, reading):
                plan, text = raw_plan, said
            else:
                plan = planner.imagine(obs, text, obs0=obs0, images=images, restart=restart)
        (p, q), rest = reading[0], tuple(reading[1:])
        alts.append(Alternative(p, q, pr, text, plan, then=rest))
    top = alts[0].probability
    notes = [f"read {w!r} as {c}" for w, c in grounding.items()]
    notes += [f"read {a!r} as {b!r}" for a, b in parse.corrections.items()]
    if parse.unknown_words:
        notes.append("ignored " + ", ".join(f"'{w}'" for w in parse.unknown_words))
    notes += list(parse.notes)
    open_role = _left_open(parse, all_options, options)
    if open_role:
        kind = "ambiguous"
        reason = open_role + "; readings: " + ", ".join(f"{a.describe()} (p = {a.probability:.2f})" for a in alts)
    elif len(options) == 1 or top >= cal.ok_threshold:
        kind = "ok"
        reason = f"put {alts[0].describe()}" + (f" (p = {top:.2f})" if len(options) > 1 else "")
    else:
        kind = "ambiguous"
        reason = (
            (parse.reason or _ambiguity(parse))
            + "; readings: "
            + ", ".join(f"{a.describe()} (p = {a.probability:.2f})" for a in alts)
        )
    second = _second_reader(raw_plan, said, alts[0].placements) if kind == "ok" and parse.reader == "grammar" else ""
    if second:
        kind, reason = "ambiguous", second + f"; readings: {alts[0].describe()} (p = {top:.2f})"
    if notes:
        reason += "; " + "; ".join(notes)
    if kind == "ok" and scene_problems:
        kind = "unfamiliar"
        reason = (
            "the scene looks unlike the scenes the planner was trained on: "
            + "; ".join(scene_problems)
            + f" (the plan would {reason})"
        )
    return Verdict(kind, reason, tuple(alts), grounding=grounding, latency_s=time.perf_counter() - t0, **base)


def _second_reader(raw_plan: "ImaginedPlan | None", said: str, reading: tuple[tuple[str, str], ...]) -> str:
    """Why the model, reading the sentence as typed, disagrees with the meaning, or "":
    the model is a second reader of what the grammar read in the model's own wording
    (``Meaning.model_readable``: "[verb] A on B", the four colours, nothing corrected)
    where it knew every word: its first placement (the first release of its plan)
    differs from the reading's first placement. A plan that places nothing says nothing
    of the sentence (the reading is planned from its canonical sentence as before).
    Sentences read by the rule-based reader are not cross-read: the model misreads
    wordings it was not trained on ("make a stack: blue at the bottom, ...")."""
    if raw_plan is None or raw_plan.unknown_words:
        return ""
    made = raw_plan.placements()
    if not made or tuple(made[0]) == tuple(reading[0]):
        return ""
    return (
        f"the model reads '{said}' as putting {made[0][0]} on {made[0][1]} first, the grammar as putting "
        f"{reading[0][0]} on {reading[0][1]} first; say which is meant"
    )


def _left_open(
    parse: Meaning, all_options: list[tuple[tuple[str, str], ...]], options: list[tuple[tuple[str, str], ...]]
) -> str:
    """Why a reading is asked about although one is left: a block the instruction does
    not say ("put the block on yellow", "the middle block") that only what can be done
    from the arrangement seen narrows to one; or ""."""
    if len(options) != 1 or len(all_options) < 2:
        return ""
    for k, (pick, place) in enumerate(parse.placements):
        for side, role, ref in ((0, "the block to move", pick), (1, "the block to put it on", place)):
            if ref.unspecified and not ref.previous and len({r[k][side] for r in all_options}) > 1:
                return (
                    f"the instruction does not say which block is {role}"
                    + (f" in placement {k + 1}" if parse.then else "")
                    + "; only one of them can be done from how the blocks stand now"
                )
    return ""


def _ambiguity(parse: Meaning) -> str:
    assert parse.pick is not None and parse.place is not None
    if parse.both_orders:
        return "two blocks are named without saying which goes on which"
    several = len(parse.placements) > 1
    open_roles, ties = [], []
    for k, (a, b) in enumerate(parse.placements, 1):
        where = f" in placement {k}" if several else ""
        for name, r in (("the block to move", a), ("the block to put it on", b)):
            if r.explicit or r.previous:
                continue
            if set(r.properties) & POSITION_WORDS:  # the camera left a near-tie
                ties.append(f"'{r.text}'{where}")
            else:
                open_roles.append(name + where)
    if ties:
        return (
            " and ".join(ties) + " fits more than one block about equally well (they are within 2 cm of each "
            "other, or 3 % of the image's width)"
        )
    return (
        "the instruction does not say which block is " + " or ".join(open_roles)
        if open_roles
        else "more than one reading fits"
    )
