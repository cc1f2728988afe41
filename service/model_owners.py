"""Trained models (ESEC, affordances) are owned and shown like memories.

A model document carries `owner`: `{group, public, memories}`. `group` and `public` work as a
memory's access (`memories.store.scoped.Grant`): a new model is private to the training token's
group unless trained with `?visibility=public` (with authentication off: public, of no group);
a replace keeps the group, and the visibility unless it names one; a model of no group is
replaced by any writer, but only admins change its visibility. `memories` names every memory the
model was trained on or skipped (its document shows their ids, labels and reasons): a token
limited to some memories (`--memories`) sees a model only when all of them are among its own,
so a limited token sees the models built from its memories and no other.

A model stored before models had owners gets one from its memories as they are stored now
(`legacy_owner`, also what `robomemory migrate` writes into it): all of them public, public
of no group; else, if every private one is of one group and none is gone, private to that
group; else private to admins (no group). Reads apply the same rule until the migration
writes it, so an older store opens and nothing it holds is shown more widely than its
memories.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from memories.store.base import Access, ConcurrentWrite, Store
from memories.store.scoped import Grant, ScopedStore
from service.problems import Problem

OWNER = "owner"
WRITE_ATTEMPTS = 3  # replaces of one model that keep losing to writes from other processes: then a 409
Visibility = Literal["private", "public"] | None


@dataclass(frozen=True)
class Owner:
    """Who may see and change one model (see the module docstring)."""

    group: str | None
    public: bool
    memories: frozenset[str]

    def as_dict(self) -> dict[str, Any]:
        return {"group": self.group, "public": self.public, "memories": sorted(self.memories)}

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any]) -> Owner:
        return cls(raw.get("group"), bool(raw.get("public", False)), frozenset(raw.get("memories") or ()))


#: model collection -> the memories a stored model names (trained on, or skipped)
MEMORIES_OF: dict[str, Callable[[Mapping[str, Any]], Iterable[str]]] = {}


def register(collection: str, memories_of: Callable[[Mapping[str, Any]], Iterable[str]]) -> None:
    """Declare a collection of owned models and how to find the memories one of them names."""
    MEMORIES_OF[collection] = memories_of


def grant_of(store: Store) -> Grant | None:
    """What the store view lets its caller do (None: authentication is off, everything)."""
    return store.grant if isinstance(store, ScopedStore) else None


def unscoped(store: Store) -> Store:
    return store.inner if isinstance(store, ScopedStore) else store


def legacy_owner(store: Store, memory_ids: Iterable[str]) -> Owner:
    """The owner of a model stored without one, from its memories as stored now."""
    ids = frozenset(memory_ids)
    raw = unscoped(store)
    heads = {m: raw.header(m) for m in ids}
    accesses = [Access.of(h) for h in heads.values() if h is not None]
    if all(a.public for a in accesses) and len(accesses) == len(ids):
        return Owner(None, True, ids)
    groups = {a.group for a in accesses if not a.public}
    if len(groups) == 1 and None not in groups and len(accesses) == len(ids):
        return Owner(next(iter(groups)), False, ids)
    return Owner(None, False, ids)


def owner_of(store: Store, collection: str, doc: Mapping[str, Any]) -> Owner:
    raw = doc.get(OWNER)
    if isinstance(raw, Mapping):
        return Owner.from_dict(raw)
    return legacy_owner(store, MEMORIES_OF[collection](doc))


def read_refusal(grant: Grant | None, owner: Owner) -> str | None:
    """Why the caller may not see a model (None: it may)."""
    if grant is None:
        return None
    if grant.ids is not None and not owner.memories <= grant.ids:
        return "it was trained on memories outside the ones this token may use"
    if grant.admin or owner.public or (owner.group is not None and owner.group == grant.group):
        return None
    return "it is private to another group" if owner.group is not None else "it is private to admins (of no group)"


def write_refusal(grant: Grant | None, owner: Owner, visibility: Visibility) -> str | None:
    """Why the caller may not replace a stored model (with `visibility`, None: kept)."""
    if grant is None:
        return None
    why = read_refusal(grant, owner)
    if why:
        return why
    if not grant.write:
        return "this token may only read"
    if not (grant.admin or owner.group is None or owner.group == grant.group):
        return "it is owned by another group"
    public = owner.public if visibility is None else visibility == "public"
    if public != owner.public and owner.group is None and not grant.admin:
        return "it was trained while authentication was off and belongs to no group: only admins change its visibility"
    return None


def forbidden(name: str, why: str, where: str) -> Problem:
    detail = f"model {name!r} is not for this token: {why}"
    return Problem.at(403, "Forbidden", where, detail, summary=detail)


def readable(store: Store, collection: str, name: str, doc: dict[str, Any] | None, where: str) -> dict[str, Any] | None:
    """`doc` (the stored model `name`, None: there is none) if the caller may see it, else a 403."""
    if doc is None:
        return None
    why = read_refusal(grant_of(store), owner_of(store, collection, doc))
    if why:
        raise forbidden(name, why, where)
    return doc


def names(store: Store, collection: str) -> list[str]:
    """The models of a collection the caller may see, by name (listings leave the others out)."""
    grant = grant_of(store)
    out = []
    for name in store.list_docs(collection):
        doc = store.get_doc(collection, name)
        if doc is not None and read_refusal(grant, owner_of(store, collection, doc)) is None:
            out.append(name)
    return out


def check_writable(store: Store, collection: str, name: str, *, replace: bool, visibility: Visibility) -> None:
    """Before training: a 409 for an existing model without `replace`, a 403 for one the caller
    may not replace (so no training is spent on a write that would be refused)."""
    doc = store.get_doc(collection, name)
    if doc is None:
        return
    if not replace:
        raise Problem.at(409, "Model exists", "/name", f"model {name!r} exists; use ?replace=true")
    why = write_refusal(grant_of(store), owner_of(store, collection, doc), visibility)
    if why:
        raise forbidden(name, why, "/name")


def save(
    store: Store, collection: str, name: str, doc: dict[str, Any], *, replace: bool, visibility: Visibility
) -> dict[str, Any]:
    """Store a trained model with its owner (see the module docstring); the document stored.

    A new one is created in one atomic step (two creators: one wins, the other gets its 409 or,
    with `replace`, is checked against the winner); a replace is checked against the model as
    stored now and committed only while it is still that one (`put_doc(expected=)`, from any
    process): a replace never commits an owner or visibility it read before another write."""
    grant = grant_of(store)
    memories = frozenset(MEMORIES_OF[collection](doc))
    with store.exclusive(f"\0model\0{collection}\0{name}"):
        for _ in range(WRITE_ATTEMPTS):
            stored = store.get_doc(collection, name)
            if stored is None:
                group = None if grant is None else grant.group
                public = visibility == "public" if visibility is not None else grant is None
                created = {**doc, OWNER: Owner(group, public, memories).as_dict()}
                if store.put_doc(collection, name, created, replace=False):
                    return created
                stored = store.get_doc(collection, name)
            if not replace:
                raise Problem.at(409, "Model exists", "/name", f"model {name!r} exists; use ?replace=true")
            if stored is None:
                continue  # deleted meanwhile: create it
            owner = owner_of(store, collection, stored)
            why = write_refusal(grant, owner, visibility)
            if why:
                raise forbidden(name, why, "/name")
            public = owner.public if visibility is None else visibility == "public"
            replaced = {**doc, OWNER: Owner(owner.group, public, memories).as_dict()}
            if store.put_doc(collection, name, replaced, expected=stored):
                return replaced
    raise ConcurrentWrite(f"model {name!r} kept changing while it was replaced")


def migrate(store: Store) -> list[str]:
    """Write an owner into every model stored without one (`legacy_owner`); the steps done."""
    done = []
    for collection, memories_of in MEMORIES_OF.items():
        n = 0
        for name in store.list_docs(collection):
            doc = store.get_doc(collection, name)
            if doc is not None and not isinstance(doc.get(OWNER), Mapping):
                doc[OWNER] = legacy_owner(store, memories_of(doc)).as_dict()
                store.put_doc(collection, name, doc, replace=True)
                n += 1
        if n:
            done.append(f"owners written into {n} {collection.replace('_', ' ')}")
    return done


def visibility_of(owner: Mapping[str, Any] | None) -> str | None:
    """What a model summary shows of its owner ("public" / "private"; None for the shipped one)."""
    if not isinstance(owner, Mapping):
        return None
    return "public" if owner.get("public") else "private"
