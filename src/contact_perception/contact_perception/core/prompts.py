"""Text prompts → words the backends can ground, and the attributes every backend can score.

A prompt such as "the handle of the cup", "microwave door", "small red mug on the left" is split into

- *name words* (``cup``, ``handle``, ``microwave``, ``door``): matched against object and part names (ground
  truth) or against the nouns the geometric backend has size/shape priors for;
- *attribute words*: a colour name, a size class (``small``, ``large``, ``biggest``), a shape (``flat``,
  ``tall``) and position words (``left``, ``right``, ``front``/``near``, ``back``/``far``, ``middle``), which
  any backend scores on a candidate's pixels and points.

Positions are as seen in the image: "left" is towards the image's left edge, "front" nearer to the camera.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

ALL = "*"  # the prompt for "every object the backend finds"

_STOP = {
    "the", "a", "an", "some", "this", "that", "these", "those", "please", "me", "my", "of", "on", "in", "with",
    "at", "from", "for", "to", "and", "its", "it", "is", "which", "one", "ones", "side", "placed", "lying",
    "standing", "sitting",
}  # fmt: skip
GENERIC = {"object", "thing", "item", "stuff", "piece", "part", "shape"}
# Words that name a part of something (a door of a microwave, the handle of a cup): its hidden side faces the
# body it belongs to, not open space.
PART_WORDS = frozenset({"door", "drawer", "handle", "lid", "knob"})

COLOURS = ("red", "orange", "yellow", "green", "blue", "purple", "pink", "brown", "white", "grey", "black")
_COLOUR_SYNONYMS = {
    "gray": "grey", "silver": "grey", "violet": "purple", "magenta": "purple", "lilac": "purple", "navy": "blue",
    "cyan": "blue", "turquoise": "blue", "tan": "brown", "beige": "brown", "wooden": "brown", "golden": "yellow",
    "gold": "yellow", "crimson": "red", "scarlet": "red", "rose": "pink",
}  # fmt: skip
_SIZES = {
    "small": "small", "little": "small", "tiny": "small", "mini": "small", "medium": "medium",
    "large": "large", "big": "large", "huge": "large", "giant": "large",
}  # fmt: skip
_RANKS = {  # superlatives: (attribute, larger is better)
    "biggest": ("volume", True), "largest": ("volume", True), "smallest": ("volume", False),
    "tallest": ("height", True), "highest": ("top", True), "shortest": ("height", False),
    "lowest": ("top", False),
}  # fmt: skip
_SHAPES = {"flat": "flat", "thin": "flat", "tall": "tall", "long": "long", "round": "round", "square": "square"}
_POSITIONS = {
    "left": "left", "leftmost": "left", "right": "right", "rightmost": "right", "front": "front",
    "near": "front", "nearest": "front", "closest": "front", "close": "front", "back": "back", "rear": "back",
    "behind": "back", "far": "back", "farthest": "back", "furthest": "back", "middle": "middle",
    "center": "middle", "centre": "middle", "central": "middle",
}  # fmt: skip

# Words that name the same kind of thing (the first of each group is the canonical one).
SYNONYM_GROUPS: tuple[tuple[str, ...], ...] = (
    ("cup", "mug"),
    ("milk", "carton"),
    ("fridge", "refrigerator"),
    ("microwave", "oven"),
    ("bread", "toast", "slice"),
    ("plate", "dish", "saucer"),
    ("teddy", "bear", "toy"),
    ("duck", "duckie", "duckling"),
    ("table", "counter", "desk"),
    ("handle", "grip", "knob"),
    ("door", "lid"),
    ("body", "base"),
    ("box", "package"),
)
_CANONICAL = {w: group[0] for group in SYNONYM_GROUPS for w in group}


def canonical(word: str) -> str:
    """A word's synonym-group representative (``mug`` → ``cup``); other words unchanged."""
    return _CANONICAL.get(word, word)


def name_words(name: str) -> set[str]:
    """Canonical words of an object or link name: ``milk_box`` → {milk, box}, ``blob_607`` → {blob},
    ``baseLink`` → {base, link} (digits dropped, camelCase split)."""
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    words = re.split(r"[^A-Za-z]+", spaced.lower())
    return {canonical(_singular(w)) for w in words if w}


def _singular(word: str) -> str:
    if len(word) > 3 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 3 and word.endswith(("ches", "shes", "xes", "ses")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


@dataclass(frozen=True)
class Prompt:
    """A parsed prompt."""

    text: str
    words: tuple[str, ...]  # canonical name words, in order
    colours: tuple[str, ...] = ()
    size: str | None = None
    rank: tuple[str, bool] | None = None
    shapes: tuple[str, ...] = ()
    positions: tuple[str, ...] = ()
    generic: bool = False  # said "object"/"thing"

    @property
    def everything(self) -> bool:
        return self.text.strip() == ALL

    @property
    def has_attributes(self) -> bool:
        return bool(self.colours or self.size or self.rank or self.shapes or self.positions)


def parse_prompt(text: str) -> Prompt:
    """Split a prompt into name words and attributes (see the module docstring)."""
    raw = text.strip()
    if raw == ALL:
        return Prompt(raw, ())
    tokens = re.split(r"[^a-z0-9]+", raw.lower().replace("'s ", " "))
    words: list[str] = []
    colours: list[str] = []
    shapes: list[str] = []
    positions: list[str] = []
    size = None
    rank = None
    generic = False
    for t in tokens:
        if not t or t in _STOP or t.isdigit():
            continue
        if t in COLOURS or t in _COLOUR_SYNONYMS:
            colours.append(_COLOUR_SYNONYMS.get(t, t))
        elif t in _SIZES:
            size = _SIZES[t]
        elif t in _RANKS:
            rank = _RANKS[t]
        elif t in _SHAPES:
            shapes.append(_SHAPES[t])
        elif t in _POSITIONS:
            positions.append(_POSITIONS[t])
        else:
            s = _singular(t)
            if s in GENERIC:
                generic = True
            else:
                words.append(canonical(s))
    return Prompt(raw, tuple(words), tuple(colours), size, rank, tuple(shapes), tuple(positions), generic)


# ---------------------------------------------------------------------------------------------------------------
# Attributes of a candidate and how well a prompt's attribute words fit them
# ---------------------------------------------------------------------------------------------------------------


def _hue_table() -> np.ndarray:
    """Colour index of each of OpenCV's 256 full-range hue values (before the value/saturation rules)."""
    hue = np.arange(256) * (360.0 / 256.0)
    idx = {name: i for i, name in enumerate(COLOURS)}
    return np.select(
        [hue < 12, hue < 40, hue < 70, hue < 165, hue < 255, hue < 290, hue < 335],
        [idx["red"], idx["orange"], idx["yellow"], idx["green"], idx["blue"], idx["purple"], idx["pink"]],
        default=idx["red"],
    ).astype(np.int8)


_HUE_TABLE = _hue_table()
_IDX = {name: i for i, name in enumerate(COLOURS)}


def colour_names(rgb: np.ndarray) -> np.ndarray:
    """Colour name index (into :data:`COLOURS`) of each uint8 RGB pixel (N, 3), from its hue, saturation and
    value (shading-tolerant: dark = black, unsaturated = white/grey, dark orange/red = brown)."""
    import cv2

    px = np.asarray(rgb, dtype=np.uint8).reshape(-1, 1, 3)
    hsv = cv2.cvtColor(px, cv2.COLOR_RGB2HSV_FULL).reshape(-1, 3)
    h8 = hsv[:, 0]
    hue = h8.astype(np.float32) * np.float32(360.0 / 256.0)
    sat = hsv[:, 1].astype(np.float32) / 255.0
    val = hsv[:, 2].astype(np.float32) / 255.0
    idx = _IDX
    out = np.full(len(hsv), idx["grey"], dtype=np.int8)
    coloured = (sat > 0.25) & (sat * val > 0.08)
    out[coloured] = _HUE_TABLE[h8[coloured]]
    warm = coloured & (hue >= 12) & (hue < 45)
    out[warm & ((sat < 0.6) | (val < 0.55))] = idx["brown"]  # wood, bread, cardboard: unsaturated or dark orange
    reddish = coloured & ((hue < 12) | (hue >= 345))
    out[reddish & (sat < 0.45) & (val > 0.6)] = idx["pink"]  # light red
    out[coloured & (hue >= 40) & (hue < 70) & (val < 0.45)] = idx["green"]  # dark yellow: olive
    grey = ~coloured
    out[grey & (val >= 0.68)] = idx["white"]  # white under the scene's shading
    out[grey & (val < 0.22)] = idx["black"]
    out[coloured & (val < 0.15)] = idx["black"]
    return out


def colour_shares(rgb: np.ndarray) -> dict[str, float]:
    """Share of each colour name among the pixels (N, 3), largest first."""
    names = colour_names(rgb)
    if len(names) == 0:
        return {}
    counts = np.bincount(names, minlength=len(COLOURS)) / len(names)
    order = np.argsort(-counts)
    return {COLOURS[i]: float(counts[i]) for i in order if counts[i] > 0}


def dominant_colour(shares: dict[str, float]) -> str:
    return next(iter(shares), "grey")


_NEAR_COLOURS = {frozenset(p) for p in (("white", "grey"), ("grey", "black"), ("red", "pink"), ("orange", "brown"),
                                        ("orange", "yellow"), ("purple", "pink"), ("red", "orange"),
                                        ("blue", "purple"))}


@dataclass
class Candidate:
    """What a backend knows about one segment when it scores prompts."""

    key: str  # unique within the frame
    label: str  # the name a backend gives it when asked for everything ("*")
    pixels: int
    centre_px: tuple[float, float]  # mean (u, v)
    depth_m: float  # median depth
    colours: dict[str, float] = field(default_factory=dict)
    size_m: tuple[float, float, float] | None = None  # footprint major, footprint minor, height
    top_m: float | None = None  # highest point above the support / base
    words: frozenset[str] = frozenset()  # name words (ground truth) or fitted nouns (geometric)
    score: float = 1.0  # the backend's own confidence in the segment


def colour_score(prompt: Prompt, cand: Candidate) -> float:
    if not prompt.colours:
        return 1.0
    score = 1.0
    for colour in prompt.colours:
        share = cand.colours.get(colour, 0.0)
        best = dominant_colour(cand.colours)
        if best == colour or share >= 0.35:
            s = 1.0
        elif share >= 0.15:
            s = 0.75
        elif frozenset((best, colour)) in _NEAR_COLOURS:
            s = 0.4
        else:
            s = 0.05
        score *= s
    return score


_SIZE_LIMITS_M = {"small": (0.0, 0.13), "medium": (0.10, 0.32), "large": (0.28, math.inf)}


def size_score(prompt: Prompt, cand: Candidate) -> float:
    score = 1.0
    if cand.size_m is None:
        return score
    major, minor, height = cand.size_m
    extent = max(major, minor, height)
    if prompt.size is not None:
        lo, hi = _SIZE_LIMITS_M[prompt.size]
        score *= 1.0 if lo <= extent <= hi else 0.15
    for shape in prompt.shapes:
        if shape == "flat":
            score *= 1.0 if height < 0.35 * major and height < 0.05 else 0.15
        elif shape == "tall":
            score *= 1.0 if height > 1.3 * major else 0.2
        elif shape == "long":
            score *= 1.0 if major > 2.0 * max(minor, height) else 0.2
        elif shape in ("round", "square"):
            score *= 1.0 if minor > 0.7 * major else 0.3
    return score


def rank_scores(prompt: Prompt, cands: Sequence[Candidate], base: np.ndarray | None = None) -> np.ndarray:
    """Position and superlative factors for each candidate (1 = fits best).

    Ranks are among the candidates that fit the rest of the prompt: with ``base`` (their scores without the
    position words), those within half of the best; "the white plate on the right" is the rightmost of the white
    plates, not of everything on the table.  Candidates outside that set get 0.1.
    """
    n = len(cands)
    out = np.ones(n)
    if n == 0 or not (prompt.positions or prompt.rank):
        return out
    if base is not None and np.max(base) > 0:
        eligible = np.flatnonzero(base >= 0.5 * np.max(base))
        if len(eligible) < n:
            inner = rank_scores(prompt, [cands[i] for i in eligible])
            out[:] = 0.1
            out[eligible] = inner
            return out

    def by(values: np.ndarray, larger_first: bool) -> np.ndarray:
        order = np.argsort(-values if larger_first else values, kind="stable")
        ranks = np.empty(n)
        ranks[order] = np.arange(n)
        return 1.0 / (1.0 + 1.5 * ranks)  # best 1, second 0.4, third 0.25, ...

    u = np.array([c.centre_px[0] for c in cands])
    d = np.array([c.depth_m for c in cands])
    for pos in prompt.positions:
        if pos == "left":
            out *= by(u, False)
        elif pos == "right":
            out *= by(u, True)
        elif pos == "front":
            out *= by(d, False)
        elif pos == "back":
            out *= by(d, True)
        elif pos == "middle":
            out *= by(-np.abs(u - np.median(u)), True)
    if prompt.rank is not None:
        attr, larger = prompt.rank
        sizes = [c.size_m or (0.0, 0.0, 0.0) for c in cands]
        if attr == "volume":
            values = np.array([a * b * max(c, 1e-3) for a, b, c in sizes])
        elif attr == "height":
            values = np.array([s[2] for s in sizes])
        else:
            values = np.array([c.top_m if c.top_m is not None else 0.0 for c in cands])
        out *= by(values, larger)
    return out
