"""Registry of relation calculi (QSRlib-style): one table every consumer enumerates.

Each entry is a `Calculus` (`parsers.spatial.calculus`) declaring its name, arity, dependencies
and symbols. Relation records are named `<calculus>.<Name>` (`static.Above`,
`inference.On`); a bare name or symbol (`Above`, `Ab`) means that relation in the first
registered calculus that has it. Register new calculi by adding a line at the bottom of this module.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from parsers.spatial import directional, esec_calculi, inference, learned
from parsers.spatial.calculus import Calculus, CalculusError, Context, Symbol

__all__ = ["CALCULI", "Calculus", "CalculusError", "Context", "RelationKey", "Symbol", "register"]

CALCULI: dict[str, Calculus] = {}


@dataclass(frozen=True)
class RelationKey:
    """One relation of one calculus, as records name it."""

    calculus: str
    name: str
    code: str
    arity: int
    symmetric: bool

    @property
    def key(self) -> str:
        return f"{self.calculus}.{self.name}"


def register(calculus: Calculus) -> Calculus:
    """Add a calculus; its dependencies must be registered already (so the table stays ordered)."""
    if calculus.name in CALCULI:
        raise CalculusError(f"a calculus named {calculus.name!r} is registered already")
    missing = [n for n in calculus.needs if n not in CALCULI]
    if missing:
        raise CalculusError(f"calculus {calculus.name!r} needs unregistered calculi {missing}")
    CALCULI[calculus.name] = calculus
    return calculus


def unregister(name: str) -> None:
    dependants = [c.name for c in CALCULI.values() if name in c.needs]
    if dependants:
        raise CalculusError(f"calculi {dependants} need {name!r}")
    CALCULI.pop(name)


@contextmanager
def registered(calculus: Calculus) -> Iterator[Calculus]:
    """A calculus registered for the length of a `with` block (experiments, tests)."""
    register(calculus)
    try:
        yield calculus
    finally:
        unregister(calculus.name)


def derived_calculi() -> tuple[str, ...]:
    """The calculi `derive` runs at ingestion, in registration (= dependency) order."""
    return tuple(n for n, c in CALCULI.items() if c.derive)


def resolve(names: Iterable[str]) -> list[Calculus]:
    """The named calculi and everything they need, each once, dependencies first."""
    out: list[Calculus] = []

    def visit(name: str, path: tuple[str, ...]) -> None:
        if name not in CALCULI:
            raise CalculusError(f"no calculus {name!r}; registered: {list(CALCULI)}")
        if name in path:
            raise CalculusError(f"calculi depend on each other in a cycle: {' -> '.join((*path, name))}")
        calc = CALCULI[name]
        if any(c.name == name for c in out):
            return
        for dep in calc.needs:
            visit(dep, (*path, name))
        out.append(calc)

    for n in names:
        visit(n, ())
    return out


def run(ctx: Context, names: Sequence[str]) -> Context:
    """Run the named calculi (with their dependencies) on a context holding `scene` and `tol`.

    Each one's checked masks go to `ctx["holds"][name]`; `ctx["run"]` lists what ran, in order,
    and `ctx["calculi"]` keeps their declarations (records are made from those).
    """
    scene = ctx["scene"]
    n_f, n_o = scene.t.shape[0], len(scene.ids)
    ctx.setdefault("holds", {})
    ctx.setdefault("run", [])
    ctx.setdefault("calculi", {})
    for calc in resolve(names):
        if calc.name in ctx["holds"]:
            continue
        ctx["holds"][calc.name] = calc.checked(calc.compute(ctx), n_f, n_o)
        ctx["run"].append(calc.name)
        ctx["calculi"][calc.name] = calc
    return ctx


def relation_keys() -> list[RelationKey]:
    """Every relation of every registered calculus."""
    return [RelationKey(c.name, s.name, s.code, c.arity, s.symmetric) for c in CALCULI.values() for s in c.symbols]


def lookup(value: str) -> list[RelationKey]:
    """The relations a user's word names, case-insensitively: `static.Above` or `static.Ab` (that
    calculus), `Above` or `Ab` (the first registered calculus that has it — the ESEC calculi come
    first, so bare names keep their ESEC meaning), or a calculus name (all its relations)."""
    v = value.strip().lower()
    keys = relation_keys()
    calc, _, rel = v.rpartition(".")
    if calc:
        return [k for k in keys if k.calculus.lower() == calc and rel in (k.name.lower(), k.code.lower())]
    found = [k for k in keys if v in (k.name.lower(), k.code.lower())]
    if found:
        return [k for k in found if k.calculus == found[0].calculus]
    return [k for k in keys if k.calculus.lower() == v]


def symmetric(calculus: str, name: str) -> bool:
    """Whether records of this relation hold in both argument orders (unknown: False)."""
    calc = CALCULI.get(calculus)
    return any(s.name == name and s.symmetric for s in calc.symbols) if calc else False


def contract() -> list[dict[str, Any]]:
    return [c.describe() for c in CALCULI.values()]


# register new calculi below, each after the calculi it needs
register(esec_calculi.TOUCHING)
register(esec_calculi.STATIC)
register(esec_calculi.DYNAMIC_CALCULUS)
register(esec_calculi.BETWEEN)
register(directional.FUNDAMENTAL)
register(learned.LEARNED)
register(inference.INFERENCE)
register(inference.MULTIOBJECT)
register(inference.LEARNED_INFERENCE)

DEFAULT_CALCULI = ("touching", "static", "dynamic")
