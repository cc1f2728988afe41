"""Force-event parsing: events -> situations -> motions -> activities (pure, no reasoner).

`derive(memory)` is the entry point; see `parsers/force/README.md` for every convention.
"""

from __future__ import annotations

from typing import Any

from memories.model import Memory
from parsers.force import activities, expansion, motions
from parsers.force.events import EventIndex
from parsers.force.fluids import resolve_fluids, resolve_sources
from parsers.force.kinds import Kinds

FORCE_EVENT_TYPES = frozenset(
    {"ContactEvent", "LeavingContactEvent", "FluidFlowEvent", "CreationEvent", "DestructionEvent"}
)


def _situations_and_candidates(events, stream, kinds):
    sits = expansion.situation_items(expansion.expand(events))
    index = EventIndex(events)
    return sits, index, motions.candidates(stream, sits, index, kinds)


def derive(memory: Memory) -> dict[str, list[dict[str, Any]]]:
    """Situations, derived motions and activities of one memory.

    Flow events that name no source get the container carried at their time, which needs
    the carrying motions; when any source is filled in, the situations are expanded again.
    """
    kinds = Kinds(memory.items("objects"))
    events = [e for e in memory.items("events") if e.get("type") in FORCE_EVENT_TYPES]
    events = resolve_fluids(events, kinds)
    stream = list(memory.items("motions"))
    sits, index, cands = _situations_and_candidates(events, stream, kinds)
    carried = [(c["object"], c["start"], c["end"]) for c in cands]
    events, changed = resolve_sources(events, carried, kinds)
    if changed:
        sits, index, cands = _situations_and_candidates(events, stream, kinds)
    mctx = motions.Context(sits, index, kinds, memory.objects_by_id())
    derived_motions = motions.classify(cands, mctx)
    actx = activities.Context(events, sits, derived_motions, kinds, index)
    acts = activities.parse(actx)
    return {"situations": sits, "derived_motions": derived_motions, "activities": acts}


__all__ = ["derive"]
