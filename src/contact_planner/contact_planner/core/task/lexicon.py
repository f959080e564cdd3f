"""Words of instructions and object labels: tokens, synonyms, verbs, directions and quantities.

Matching works on canonical words: lower case, singular, the first word of a synonym group (``mug`` → ``cup``,
``oven`` → ``microwave``, ``refrigerator`` → ``fridge``).  Nothing here knows a sentence: the rules backend finds
the verb, the object mentions and the prepositions between them, wherever they stand.
"""

from __future__ import annotations

import math
import re

# The first word of each group is the canonical one.
SYNONYM_GROUPS: tuple[tuple[str, ...], ...] = (
    ("cup", "mug", "glass", "tumbler"),
    ("milk", "carton"),
    ("fridge", "refrigerator", "icebox", "freezer"),
    ("microwave", "oven"),
    ("bread", "toast", "slice", "loaf"),
    ("plate", "dish", "saucer"),
    ("toaster",),
    ("table", "counter", "countertop", "desk", "worktop", "tabletop"),
    ("handle", "grip", "knob"),
    ("door", "lid", "hatch"),
    ("drawer",),
    ("body", "base"),
    ("box", "package", "pack"),
    ("rope", "cable", "string", "cord"),
    ("cloth", "towel", "napkin", "rag", "fabric"),
    ("tshirt", "shirt", "tee"),
    ("plasticine", "clay", "dough"),
)
_CANONICAL = {w: group[0] for group in SYNONYM_GROUPS for w in group}

STOP = {
    "the", "a", "an", "some", "this", "that", "these", "those", "please", "me", "my", "of", "with", "its", "it",
    "is", "which", "one", "could", "would", "can", "you", "kindly", "now", "robot", "go", "ahead", "and", "then",
    "up", "i", "want", "like", "to", "be", "so", "just", "also", "again", "your", "for", "us",
}  # fmt: skip
PART_WORDS = {"door", "drawer", "handle", "body"}

# Verb families (canonical verb → the words that say it).
VERBS: dict[str, tuple[str, ...]] = {
    "put": ("put", "place", "set", "move", "insert", "drop", "load", "transfer", "bring", "stick", "pop", "lay",
            "position", "carry", "stash", "store"),
    "open": ("open", "unlock", "unclose"),
    "close": ("close", "shut", "closing"),
    "take": ("take", "remove", "get", "fetch", "retrieve", "extract", "unload"),
    "pick": ("pick", "grab", "grasp", "lift", "raise", "hold", "seize"),
    "push": ("push", "slide", "shove", "nudge", "press"),
    "pull": ("pull", "drag", "draw", "tug"),
    "rotate": ("rotate", "turn", "spin", "twist", "revolve"),
    "fold": ("fold", "crease"),
    "rearrange": ("rearrange", "arrange", "shape", "form", "bend", "reshape", "make", "lay", "curve"),
    "breakfast": ("breakfast",),
}
_VERB_OF = {}
for _verb, _words in VERBS.items():
    for _w in _words:
        _VERB_OF.setdefault(_w, _verb)

IN_WORDS = {"in", "into", "inside", "within"}
ON_WORDS = {"on", "onto", "atop", "upon", "top", "over"}
OUT_WORDS = {"out", "from", "outside", "off"}
TO_WORDS = {"to", "toward", "towards", "next", "beside", "near"}

# Directions in the robot base frame (REP 103: x forward, y left, z up).
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0), "forwards": (1.0, 0.0, 0.0), "away": (1.0, 0.0, 0.0), "ahead": (1.0, 0.0, 0.0),
    "back": (-1.0, 0.0, 0.0), "backward": (-1.0, 0.0, 0.0), "backwards": (-1.0, 0.0, 0.0),
    "closer": (-1.0, 0.0, 0.0), "me": (-1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0),
}  # fmt: skip
CLOCKWISE = {"clockwise", "cw"}
COUNTER_CLOCKWISE = {"counterclockwise", "anticlockwise", "ccw", "counter-clockwise", "anti-clockwise"}

_UNITS_M = {"m": 1.0, "meter": 1.0, "metre": 1.0, "meters": 1.0, "metres": 1.0, "cm": 0.01, "centimeter": 0.01,
            "centimetre": 0.01, "centimeters": 0.01, "centimetres": 0.01, "mm": 0.001, "millimeter": 0.001,
            "millimetre": 0.001, "millimeters": 0.001, "millimetres": 0.001}  # fmt: skip
_UNITS_RAD = {"deg": math.pi / 180, "degree": math.pi / 180, "degrees": math.pi / 180, "°": math.pi / 180,
              "rad": 1.0, "radian": 1.0, "radians": 1.0}  # fmt: skip
_NUMBER = r"(\d+(?:\.\d+)?)"


def singular(word: str) -> str:
    if len(word) > 3 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 3 and word.endswith(("ches", "shes", "xes", "sses")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us")):
        return word[:-1]
    return word


def canonical(word: str) -> str:
    """A word's canonical form: lower case, singular, its synonym group's first word."""
    w = word.lower()
    return _CANONICAL.get(w, _CANONICAL.get(singular(w), singular(w)))


def tokens(text: str) -> list[str]:
    """Lower-case word tokens (``t-shirt`` → ``tshirt``, possessive ``'s`` dropped, digits kept)."""
    text = re.sub(r"(?i)\bt-shirts?\b", "tshirt", text)
    text = re.sub(r"(?i)(?<=\w)'s\b", "", text)
    return re.findall(r"[a-z]+|\d+(?:\.\d+)?", text.lower())


def name_words(label: str) -> list[str]:
    """Canonical content words of an object label (``milk_box`` → [milk, box], ``the door of the fridge`` →
    [door, fridge]; digits and stop words dropped)."""
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", label).replace("_", " ")
    return [canonical(t) for t in tokens(spaced) if not t.isdigit() and t not in STOP]


def verb_of(word: str) -> str | None:
    """The verb family a word says (``place`` → ``put``), or ``None``."""
    return _VERB_OF.get(word) or _VERB_OF.get(singular(word))


def distance_m(text: str) -> float | None:
    """The first length in ``text`` [m] ("by 10 cm" → 0.1), or ``None``."""
    for m in re.finditer(_NUMBER + r"\s*([a-z]+)", text.lower()):
        if m.group(2) in _UNITS_M:
            return float(m.group(1)) * _UNITS_M[m.group(2)]
    return None


def angle_rad(text: str) -> float | None:
    """The first angle in ``text`` [rad] ("90 degrees" → π/2, "a quarter turn" → π/2), or ``None``."""
    low = text.lower()
    for m in re.finditer(_NUMBER + r"\s*(°|[a-z]+)", low):
        if m.group(2) in _UNITS_RAD:
            return float(m.group(1)) * _UNITS_RAD[m.group(2)]
    if "quarter" in low:
        return math.pi / 2
    if "half turn" in low or "half a turn" in low or "upside" in low or "around" in low:
        return math.pi
    return None
