"""The object a CRAM designator designates, read from the log's designator chain.

CRAM describes the things a plan acts on with designators and *equates* a designator with a
newer one as it learns more (`cram_equate_designators`: the older designator's
`knowrob:successorDesignator` is the newer one, which gets an `equationTime`). Equated
designators describe one entity. An object individual of the log names the designator that
describes it (`knowrob:designator`: the object a perception returned). So an action whose
`objectActedOn` is a designator acts on:

1. the object naming that designator, when one does;
2. else the object naming the *nearest* designator of its chain: the designators equated with
   it, in either direction (its predecessors and successors, any number of steps), nearest
   first. Equated designators describe one entity, so the nearest description that reached an
   object names it;
3. no guess otherwise: when the nearest step holds designators of several different objects,
   or the chain reaches no object at all (a put-down's designator CRAM built from the gripper's
   belief, never equated with a perception), the object is left out and the action says why in
   `unresolved` (`{property, role, designator, chain, reason}`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass, field

Node = Hashable


@dataclass(frozen=True)
class Resolution:
    """What a designator designates: `target` (an object node) or None with `reason`; `path`
    the designators from the asked one to the one the object names, `chain` its whole chain."""

    target: Node | None
    path: tuple[Node, ...] = ()
    chain: tuple[Node, ...] = ()
    reason: str | None = None


@dataclass
class Chains:
    """The log's designator chains and which object names which designator."""

    owner: dict[Node, Node] = field(default_factory=dict)
    equated: dict[Node, list[Node]] = field(default_factory=lambda: defaultdict(list))

    @classmethod
    def of(cls, successors: Iterable[tuple[Node, Node]], owners: Iterable[tuple[Node, Node]]) -> Chains:
        """From (older, newer) `successorDesignator` pairs and (object, designator) pairs; the
        first object naming a designator owns it."""
        chains = cls()
        for older, newer in successors:
            chains.equated[older].append(newer)
            chains.equated[newer].append(older)
        for obj, designator in owners:
            chains.owner.setdefault(designator, obj)
        return chains

    def resolve(self, designator: Node, name: Callable[[Node], str] = str) -> Resolution:
        """The object `designator` designates (module docstring); `name` spells nodes in reasons."""
        if designator in self.owner:
            return Resolution(self.owner[designator], (designator,), (designator,))
        previous: dict[Node, Node] = {designator: designator}
        frontier, order = [designator], [designator]
        while frontier:
            step: list[Node] = []
            for d in frontier:
                for e in sorted(self.equated.get(d, ()), key=name):
                    if e not in previous:
                        previous[e] = d
                        step.append(e)
            order += step
            owners = {self.owner[d] for d in step if d in self.owner}
            if len(owners) == 1:
                found = next(d for d in step if d in self.owner)
                return Resolution(self.owner[found], _path(previous, found), tuple(order))
            if len(owners) > 1:
                objs = ", ".join(sorted(name(o) for o in owners))
                why = f"designators equated with it at the same distance name different objects ({objs})"
                return Resolution(None, (), tuple(order), why)
            frontier = step
        if len(order) == 1:
            why = "no object of the log names this designator and it is equated with no other designator"
        else:
            why = f"no object of the log names this designator or any of the {len(order) - 1} equated with it"
        return Resolution(None, (), tuple(order), why)


def _path(previous: dict[Node, Node], end: Node) -> tuple[Node, ...]:
    path = [end]
    while previous[path[-1]] != path[-1]:
        path.append(previous[path[-1]])
    return tuple(reversed(path))
