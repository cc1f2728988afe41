"""KnowRob's own activity-parser cases, ported: the same token streams, the same expected activities.

Sources (public KnowRob repository, github.com/knowrob/knowrob):

* `src/reasoner/esg/parser.plt` (also `prolog/reasoning/map/action_parser.plt` and
  `knowrob_actions/prolog/knowrob/action_parser.plt` at 51f9379): the cases Placing, asynch,
  PickingUp, not PickingUp, PickPlace, PickPlace2 over the workflows of
  `owl/test/parser-test.owl` (Grasping_WF0, Lifting_WF0, PickingUp_WF0, Placing_WF0,
  PickPlace_WF0).
* an earlier revision of `knowrob_actions/prolog/knowrob/action_parser.plt` (`detect_activity2`
  over `force_dynamics:SupportingContact` / `EffectorContact` and `motions:GraspingMotion` /
  `ReleasingMotion`): its PickingUp case grasps an object that still rests on the table when
  the tokens end — the hand contact and the support both still going on, an **open grasp** — and
  its GraspLift case is the same grasp followed by the lift-off. The current parser's PickingUp
  needs the support to end (the `Lifting_WF0` step) and declares "not PickingUp" `[fail]`, so
  the open grasp is ported as a Grasping only: nothing left its support, so nothing was lifted.

A token `tok(T, -(X), Objs)` starts state or process X at T, `tok(T, +(X), Objs)` ends it.
Ported as a memory: `Touching` / `EffectorContact` (hand–object) and `Supporting` /
`SupportingContact` (table–object) become ContactEvent / LeavingContactEvent pairs (the table a
supporting surface, the hand a Hand), `GraspMotion` / `ReleaseMotion` (and their older names)
motions of the hand in the memory's motion stream. The memory ends at the last token; a state
without its `+` token is still going on then.

KnowRob's tasks in this code base's vocabulary: `Placing` is `Placing`, `PickPlace` is
`PickAndPlace`, `PickingUp` (Grasping, then Lifting: the support lost while touching) and the old
`GraspLift` are `PickingUp` — the TBox class of the `lift` rule's `Lifting` (grasp to lift-off,
aligned to SOMA:PickingUp). The old `PickingUp` (a grasp of an object resting on its support)
is the grasp still going on at the end: an open `Grasping` (`end: null`, `open: true`) and no
pick-up — Lifting, PickingUp and PickAndPlace need the support to end while held. One
difference is by design and asserted here: KnowRob's Grasping is the grasp *motion* (it needs a
GraspMotion); ours is the hold (the `GraspingSomething` sense: hand and object in contact while
the object moves with the hand), so the Placing case also derives the hold that ends in the
placing.
"""

from __future__ import annotations

import random

import pytest

from core.model import Memory
from memories.validation import parse_memory
from ontology.loader import is_a
from parsers.force.derive import derive

HAND, OBJECT, TABLE = "TestHand", "TestObject", "TestTable"
H, S = [HAND, OBJECT], [TABLE, OBJECT]
#: KnowRob token classes -> what they are here (force states are contacts, motions are streamed).
STATES = {"Touching", "Supporting", "EffectorContact", "SupportingContact"}
MOTIONS = {
    "GraspMotion": "GraspMotion",
    "ReleaseMotion": "ReleaseMotion",
    "GraspingMotion": "GraspMotion",
    "ReleasingMotion": "ReleaseMotion",
}

Tok = tuple[float, str, str, list[str]]


def memory(tokens: list[Tok], order: list[int] | None = None) -> Memory:
    """A v1 memory of a KnowRob token stream (validated: it is what a user would upload)."""
    end = max(t for t, *_ in tokens)
    events, motions, started = [], [], {}
    for i, (t, sign, cls, objs) in enumerate(tokens):
        if cls in STATES:
            etype = "ContactEvent" if sign == "-" else "LeavingContactEvent"
            events.append({"id": f"tok{i}", "type": etype, "time": t, "objects": list(objs)})
        elif sign == "-":
            started[cls] = (i, t)
        else:
            j, t0 = started.pop(cls)
            motions.append({"id": f"tok{j}", "type": MOTIONS[cls], "part_moved": HAND, "start": t0, "end": t})
    for cls, (j, t0) in started.items():  # a motion still going on at the end
        motions.append({"id": f"tok{j}", "type": MOTIONS[cls], "part_moved": HAND, "start": t0, "end": end})
    if order is not None:
        events = [events[k] for k in order if k < len(events)]
    doc = {
        "format": "robomemory/1",
        "memory": {"id": "knowrob-parser-case", "name": "KnowRob parser case", "start": 0.0, "end": end},
        "objects": [
            {"id": HAND, "type": "Hand"},
            {"id": OBJECT, "type": "PhysicalArtifact"},
            {"id": TABLE, "type": "PhysicalArtifact", "supporting_surface": True},
        ],
        "events": events,
        "motions": motions,
    }
    return parse_memory(doc)


def activities(tokens: list[Tok]) -> list[dict]:
    return derive(memory(tokens))["activities"]


def of(acts: list[dict], cls: str) -> list[dict]:
    """Activities of TBox class `cls` (subclasses included) acting on the test object."""
    return [a for a in acts if is_a(a["type"], cls) and a["object_acted_on"] == OBJECT]


PLACING = [
    (0.0, "-", "Touching", H),
    (0.9, "-", "Supporting", S),
    (1.0, "-", "ReleaseMotion", [HAND]),
    (3.0, "+", "Touching", H),
    (4.0, "+", "ReleaseMotion", [HAND]),
]
PICKING_UP = [
    (0.0, "-", "Supporting", S),
    (1.0, "-", "GraspMotion", [HAND]),
    (3.0, "-", "Touching", H),
    (4.0, "+", "GraspMotion", [HAND]),
    (5.0, "+", "Supporting", S),
]
NOT_PICKING_UP = [
    (0.0, "-", "Supporting", S),
    (0.5, "+", "Supporting", S),
    (1.0, "-", "GraspMotion", [HAND]),
    (3.0, "-", "Touching", H),
    (4.0, "+", "GraspMotion", [HAND]),
]
PICK_PLACE = [
    (0.0, "-", "Supporting", S),
    (1.0, "-", "GraspMotion", [HAND]),
    (3.0, "-", "Touching", H),
    (4.0, "+", "GraspMotion", [HAND]),
    (5.0, "+", "Supporting", S),
    (8.0, "-", "Supporting", S),
    (9.0, "-", "ReleaseMotion", [HAND]),
    (9.5, "+", "Touching", H),
    (10.0, "+", "ReleaseMotion", [HAND]),
]
PICK_PLACE_2 = PICK_PLACE + [
    (21.0, "-", "GraspMotion", [HAND]),
    (23.0, "-", "Touching", H),
    (24.0, "+", "GraspMotion", [HAND]),
    (25.0, "+", "Supporting", S),
    (28.0, "-", "Supporting", S),
    (29.0, "-", "ReleaseMotion", [HAND]),
    (29.5, "+", "Touching", H),
    (30.0, "+", "ReleaseMotion", [HAND]),
]
#: the earlier revision's PickingUp: the object still rests on the table when the tokens end.
OPEN_GRASP = [
    (0.0, "-", "SupportingContact", S),
    (1.0, "-", "GraspingMotion", [HAND]),
    (3.0, "-", "EffectorContact", H),
    (4.0, "+", "GraspingMotion", [HAND]),
]
GRASP_LIFT = OPEN_GRASP + [(5.0, "+", "SupportingContact", S)]


def test_placing():
    """action_parser(Placing): [action(_, Placing, _)]."""
    acts = activities(PLACING)
    (placing,) = of(acts, "Placing")
    assert (placing["start"], placing["end"]) == (0.9, 3.0)  # set down, then let go
    assert of(acts, "PickingUp") == [] and of(acts, "PickAndPlace") == []
    (hold,) = of(acts, "Grasping")  # by design: the hold that ends in the placing
    assert (hold["start"], hold["end"], hold["open"]) == (0.0, 3.0, False)


def test_asynch_token_order_does_not_matter():
    """action_parser(asynch): the tokens pushed one by one give the same parse; here, the
    same events in any document order give the same derivation."""
    base = derive(memory(PLACING))
    n = sum(1 for t in PLACING if t[2] in STATES)
    for seed in range(5):
        order = list(range(n))
        random.Random(seed).shuffle(order)
        assert derive(memory(PLACING, order)) == base


def test_picking_up_with_a_grasp_open_at_the_end():
    """action_parser(PickingUp): [action(_, PickingUp, _)] — the touching never ends."""
    acts = activities(PICKING_UP)
    (pick,) = of(acts, "PickingUp")
    assert (pick["start"], pick["end"]) == (3.0, 5.0)  # grasped, then lifted off the table at 5
    (grasp,) = of(acts, "Grasping")
    assert grasp["start"] == 3.0 and grasp["end"] is None and grasp["open"] is True
    assert of(acts, "Placing") == [] and of(acts, "PickAndPlace") == []


def test_not_picking_up_when_the_support_ended_before_the_grasp():
    """action_parser(not PickingUp): [fail] — the table stopped supporting the object at 0.5,
    before the touch; KnowRob's Grasping (motion, then touching) still parses, so does ours."""
    acts = activities(NOT_PICKING_UP)
    assert of(acts, "PickingUp") == []
    (grasp,) = of(acts, "Grasping")
    assert grasp["end"] is None and grasp["open"] is True


def test_pick_place():
    """action_parser(PickPlace): [action(_, PickPlace, _)]."""
    acts = activities(PICK_PLACE)
    (pnp,) = of(acts, "PickAndPlace")
    assert (pnp["start"], pnp["end"]) == (3.0, 9.5)
    assert [e for e in pnp["subevents"]] == ["tok4", "tok5"]  # lift-off at 5, set-down at 8
    assert len(of(acts, "PickingUp")) == 1 and len(of(acts, "Placing")) == 1


def test_pick_place_twice():
    """action_parser(PickPlace2): [action(_, PickPlace, _), action(_, PickPlace, _)]."""
    acts = activities(PICK_PLACE_2)
    pnps = of(acts, "PickAndPlace")
    assert [(a["start"], a["end"]) for a in pnps] == [(3.0, 9.5), (23.0, 29.5)]
    assert len(of(acts, "Grasping")) == 2 and not [a for a in acts if a["open"]]


def test_earlier_picking_up_is_an_open_grasp_of_a_resting_object():
    """detect_activity(PickingUp), earlier revision, with the hand contact and the support both
    going on when the tokens end: the grasp is derived, open, and nothing more — the object
    never left the table, so no Lifting, no PickingUp, no PickAndPlace (the current parser's
    PickingUp needs the support to end)."""
    acts = activities(OPEN_GRASP)
    (grasp,) = of(acts, "Grasping")
    assert grasp["start"] == 3.0 and grasp["end"] is None and grasp["open"] is True
    assert of(acts, "Lifting") == [] and of(acts, "PickingUp") == []
    assert of(acts, "PickAndPlace") == [] and of(acts, "Placing") == []
    assert [a["type"] for a in acts if a["object_acted_on"] == OBJECT] == ["Grasping"]


#: a hand touches a cup at 3 s; the cup stays on the table until the memory ends at 20 s.
TOUCH_NEVER_LIFTED = [
    (0.0, "-", "Supporting", S),
    (3.0, "-", "Touching", H),
    (19.0, "-", "GraspMotion", [HAND]),
    (20.0, "+", "GraspMotion", [HAND]),
]


@pytest.mark.parametrize("stream", [True, False])
def test_a_grasp_that_never_lifts_is_no_lift(stream):
    """An open hold of an object resting on its support to the memory's end is an open Grasping
    only: no rule may derive a Lifting / PickingUp / PickAndPlace without a lift-off."""
    tokens = TOUCH_NEVER_LIFTED if stream else [t for t in TOUCH_NEVER_LIFTED if t[2] in STATES]
    acts = activities(tokens)
    assert [(a["type"], a["start"], a["end"], a["open"]) for a in acts] == [("Grasping", 3.0, None, True)]


@pytest.mark.parametrize("tokens", [PICKING_UP, GRASP_LIFT], ids=["PickingUp", "GraspLift"])
def test_pick_up_ends_at_the_lift_off_while_held(tokens):
    """Where a pick-up is derived, its lift-off (the support's end) is inside the hold."""
    acts = activities(tokens)
    (pick,) = of(acts, "PickingUp")
    (grasp,) = of(acts, "Grasping")
    lift_off = next(t for t, sign, cls, _ in tokens if sign == "+" and cls in {"Supporting", "SupportingContact"})
    assert grasp["start"] <= pick["end"] == lift_off and pick["open"] is False


def test_earlier_grasp_lift_closes_the_pick_up():
    """detect_activity(GraspLift), earlier revision: the same grasp, then the lift-off at 5."""
    acts = activities(GRASP_LIFT)
    (pick,) = of(acts, "PickingUp")
    assert (pick["start"], pick["end"], pick["open"]) == (3.0, 5.0, False)
    (grasp,) = of(acts, "Grasping")
    assert grasp["end"] is None


@pytest.mark.parametrize("stream", [True, False])
def test_open_grasp_without_a_motion_stream(stream):
    """The open grasp does not hinge on the streamed grasp motion: hand contact alone gives it."""
    tokens = OPEN_GRASP if stream else [t for t in OPEN_GRASP if t[2] in STATES]
    (grasp,) = of(activities(tokens), "Grasping")
    assert grasp["end"] is None and grasp["open"] is True
