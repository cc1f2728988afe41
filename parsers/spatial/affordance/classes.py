"""Functional object classes and pair classes (Pieropan et al., Sec. V-A).

Four classes: tools are used to perform activities upon other objects, ingredients are what the
tools are used on, support areas support the activity, containers contain other objects. A
distance curve is symmetric, so its class is the *unordered* pair of the two objects' classes
(ten classes, `tool-ingredient`, …). Hands are not objects of the four classes: when a memory
declares them they are observed nodes of the CRF (the extension the paper's conclusion
proposes, "human interaction with objects … as a separate node connected to all objects"), and
hand–object curves have their own four pair classes (`hand-tool`, …).

`TYPE_CLASSES` is the table from object types (MANIAC labels, SOMA-style class names) to the
class a person would expect; a type matches by its name or its head noun (`CuttingBoard` →
`Board`, `DrinkingMug` → `Mug`). Types without an expected class (Ball, Arm, null) are not scored.
"""

from __future__ import annotations

import re
from itertools import combinations_with_replacement

CLASSES = ("tool", "ingredient", "support", "container")
HAND = "hand"
PAIR_CLASSES = tuple(f"{a}-{b}" for a, b in combinations_with_replacement(CLASSES, 2))
HAND_PAIR_CLASSES = tuple(f"{HAND}-{c}" for c in CLASSES)

TYPE_CLASSES: dict[str, str] = {
    **dict.fromkeys(("Knife", "Chopper", "Spoon", "Spatula", "Fork", "Whisk", "Ladle", "Peeler", "Tool"), "tool"),
    **dict.fromkeys(
        (
            "Cucumber",
            "Carrot",
            "Sausage",
            "Bread",
            "Slice",
            "Apple",
            "Liquid",
            "Tomato",
            "Onion",
            "Zucchini",
            "Orange",
            "Potato",
            "Milk",
            "Dough",
            "Pancake",
            "Ingredient",
            "Food",
            "Piece",
        ),
        "ingredient",
    ),
    **dict.fromkeys(("Board", "Plate", "Box", "Tray", "Table", "Counter", "Surface", "Support"), "support"),
    **dict.fromkeys(("Bowl", "Cup", "Mug", "Pot", "Pan", "Glass", "Jar", "Container", "Bottle"), "container"),
}
HAND_TYPES = re.compile(r"hand|gripper", re.IGNORECASE)
#: kinds whose function changes with the demonstration, so a label by kind would be a guess: a
#: box is hidden under a bowl (support), has a cup put on it (support) or holds things (container)
AMBIGUOUS_TYPES = frozenset({"Box"})


def pair_class(a: str, b: str) -> str:
    """The unordered pair class of two functional classes (a hand first)."""
    if a == HAND or b == HAND:
        other = b if a == HAND else a
        return f"{HAND}-{other}"
    i, j = sorted((CLASSES.index(a), CLASSES.index(b)))
    return f"{CLASSES[i]}-{CLASSES[j]}"


def head_noun(type_name: str) -> str:
    """`CuttingBoard` -> `Board`; `cucumber_piece` -> `Piece`."""
    words = [
        w for part in re.split(r"[_\s-]+", type_name) for w in re.findall(r"[A-Z]?[a-z0-9]+|[A-Z]+(?![a-z])", part)
    ]
    return words[-1].capitalize() if words else type_name


def expected_class(type_name: str | None) -> str | None:
    """The functional class an object of this type is expected to have (None: not known)."""
    if not type_name:
        return None
    if HAND_TYPES.search(type_name):
        return HAND
    for name in (type_name, type_name.title(), head_noun(type_name)):
        if name in TYPE_CLASSES:
            return TYPE_CLASSES[name]
    return None


def kind_class(type_name: str | None) -> str | None:
    """The class an object's kind settles (`expected_class`), None for kinds whose function
    varies (`AMBIGUOUS_TYPES`) and for hands: the labels the role model learns from."""
    cls = expected_class(type_name)
    if cls == HAND or type_name is None:
        return None
    if type_name in AMBIGUOUS_TYPES or head_noun(type_name) in AMBIGUOUS_TYPES:
        return None
    return cls
