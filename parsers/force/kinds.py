"""Object kinds of one memory: "is this object a SupportingSurface / Container / Hand?".

Answers come from the ontology's class hierarchy (`ontology.loader.is_a`, a cached rdflib
subclass map) plus the v1 flags `supporting_surface` / `container`, and `parts` for partOf.
No reasoner is involved; every answer is memoised per (object, class).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ontology.loader import is_a

#: v1 boolean object flags and the ontology class each one asserts.
FLAG_CLASSES: dict[str, str] = {"supporting_surface": "SupportingSurface", "container": "Container"}


class Kinds:
    """Type tests over a memory's objects, memoised."""

    def __init__(self, objects: Iterable[dict[str, Any]]):
        self.types: dict[str, str] = {}
        self.flags: dict[str, set[str]] = {}
        wholes: dict[str, set[str]] = {}
        for o in objects:
            oid = o["id"]
            self.types[oid] = o.get("type") or ""
            self.flags[oid] = {cls for flag, cls in FLAG_CLASSES.items() if o.get(flag)}
            for part in o.get("parts") or ():
                wholes.setdefault(part, set()).add(oid)
        self._wholes = wholes
        self._memo: dict[tuple[str, str], bool] = {}

    def is_(self, obj: str | None, cls: str) -> bool:
        """Whether object `obj` is an instance of ontology class `cls`."""
        if obj is None:
            return False
        key = (obj, cls)
        hit = self._memo.get(key)
        if hit is None:
            hit = cls in self.flags.get(obj, ()) or is_a(self.types.get(obj), cls)
            self._memo[key] = hit
        return hit

    def part_of(self, part: str, whole: str) -> bool:
        """Transitive partOf over the objects' `parts` lists (reflexive: a part is itself)."""
        seen, todo = set(), [part]
        while todo:
            p = todo.pop()
            if p == whole:
                return True
            if p not in seen:
                seen.add(p)
                todo.extend(self._wholes.get(p, ()))
        return False

    def arm_of(self, part: str) -> str | None:
        """The Arm object that `part` belongs to, if the memory declares one."""
        seen, todo = set(), [part]
        while todo:
            p = todo.pop()
            for w in self._wholes.get(p, ()):
                if self.is_(w, "Arm"):
                    return w
                if w not in seen:
                    seen.add(w)
                    todo.append(w)
        return None

    def of_class(self, cls: str) -> list[str]:
        """All object ids of class `cls`, in document order."""
        return [o for o in self.types if self.is_(o, cls)]
