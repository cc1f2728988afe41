"""Activity rules as data: patterns over motions, situations and events with order constraints.

A rule anchors on derived motions, situations or events of some ontology classes (subclasses
included) and binds further parts, each an event/situation/motion involving the anchor's
object, constrained by Allen relations between bindings (`parsers.allen`). The first complete
binding in each part's preference order (`latest` / `earliest`) wins, with backtracking, so
every anchor yields at most one activity per rule. Named checks and extras (`checks`,
`extras`) are looked up in `parsers.force.activities.CHECKS` / `EXTRAS`.

References inside constraints: a variable name (its interval; events are points), or
`var.start` / `var.end` (points; an open end is +infinity). The anchor is always `s`.

What a rule *expects* is declared with it (`Expects`): the contacts the activity accounts
for, besides the contact events in its evidence. Motion classes declare theirs in
`MOTION_EXPECTS` (inherited down the TBox: a CuttingMotion expects what a CarryingMotion
does, and more). A Collision is a contact during an activity that nothing derived expects.

Adding a rule = appending one `Rule` to `RULES`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial


@dataclass(frozen=True)
class Part:
    """One more item the pattern needs (or, with `absent`, must not find)."""

    var: str
    kind: str  # "event" | "situation" | "motion"
    types: tuple[str, ...]
    #: the part must involve the anchor's object (for events: as one of its objects).
    on_anchor_object: bool = True
    #: motions/situations only: the part must list the anchor in its evidence.
    cites_anchor: bool = False
    #: for contact events: the other object must be of this class.
    partner_class: str | None = None
    #: for contact events: the contact must be support, not a touch while held
    #: (`parsers.force.support`: a tool's stroke on its work surface is no lift-off or set-down).
    support: bool = False
    constraints: tuple[tuple[str, str, str], ...] = ()
    prefer: str = "earliest"  # or "latest"
    checks: tuple[str, ...] = ()
    absent: bool = False


@dataclass(frozen=True)
class Expects:
    """Contacts between `a` and `b` that an activity or motion accounts for, within `window`.

    `a` / `b` are object references: `var.key` (a key of a bound item, e.g. `s.carried`,
    `_pour_target.target`; the anchor is `s`), a named object set of
    `activities.OBJECT_SETS` (e.g. `cut_objects`), `@Class` (any object of that ontology
    class) or `*` (any object). Order is irrelevant: contacts are unordered pairs.
    `window` is `span` (the activity's or motion's interval, closed) or `from-start` (its
    start onwards: a poured fluid stays on its target after the flow ends).
    """

    a: str
    b: str
    window: str = "span"


@dataclass(frozen=True)
class Rule:
    name: str
    produces: str
    anchor_kind: str  # "motion" | "situation" | "event"
    anchor_types: tuple[str, ...]
    parts: tuple[Part, ...] = ()
    #: checks on the anchor alone, before any part is bound.
    anchor_checks: tuple[str, ...] = ()
    #: checks on the complete binding.
    checks: tuple[str, ...] = ()
    #: functions adding keys (e.g. `target`) to the activity; returning None rejects it.
    extras: tuple[str, ...] = ()
    #: the activity's interval: hull of these references.
    span: tuple[str, ...] = ("s",)
    #: contacts the activity accounts for besides the contact events in its evidence.
    expects: tuple[Expects, ...] = ()
    doc: str = field(default="", compare=False)


SUPPORT = "SupportingSurface"


def loses_support(var: str, *constraints: tuple[str, str, str], prefer: str = "earliest") -> Part:
    """The anchor's object leaves contact with a supporting surface (a support, not a touch)."""
    return Part(
        var,
        "event",
        ("LeavingContactEvent",),
        partner_class=SUPPORT,
        support=True,
        constraints=constraints,
        prefer=prefer,
    )


def gains_support(var: str, *constraints: tuple[str, str, str], prefer: str = "earliest") -> Part:
    """The anchor's object comes to rest on a supporting surface."""
    return Part(
        var, "event", ("ContactEvent",), partner_class=SUPPORT, support=True, constraints=constraints, prefer=prefer
    )


#: the pouring motion whose subgoal the anchoring flow situation is (or, `absent`, none is)
POURING_MOTION = Part("m", "motion", ("PouringMotion",), on_anchor_object=False, cites_anchor=True)

#: rules anchored on a carrying motion, a fluid-flow situation, a contact situation
on_carrying = partial(Rule, anchor_kind="motion", anchor_types=("CarryingMotion",))
on_flow = partial(Rule, anchor_kind="situation", anchor_types=("FluidFlowSituation",))
on_contact = partial(Rule, anchor_kind="situation", anchor_types=("ContactSituation",))

#: the carried object held by its carrier, and set down on / lifted off supporting surfaces.
HELD = (Expects("s.carried", "s.contact_part"), Expects("s.carried", f"@{SUPPORT}"))

#: motion class -> contacts a motion of that class (or of a subclass) accounts for.
MOTION_EXPECTS: dict[str, tuple[Expects, ...]] = {
    # a bare ArmMotion asserts no event: its contact, if during an activity, is a collision
    "ArmMotion": (),
    "CarryingMotion": HELD,
    # the cut itself, and the tool going through onto whatever the cut object rests on
    "CuttingMotion": (Expects("s.carried", "cut_objects"), Expects("s.carried", "cut_supports")),
    # the fluid inside the container it flows out of
    "PouringMotion": (Expects("s.carried", "subgoal_fluids"),),
}

#: a held tool touches what it works on, which may be lifted off and land on its surface again.
WORKED = (
    Expects("_tool_work.tool", "_tool_work.target"),
    Expects("_tool_work.tool", "_tool_work.surface"),
    Expects("_tool_work.target", "_tool_work.surface", window="from-start"),
)

#: a flowing fluid touches whatever it lands on: that landing is what the flow activity is.
LANDING = (Expects("s.fluid", "*", window="from-start"), Expects("s.fluid", "s.source"))

RULES: tuple[Rule, ...] = (
    on_carrying(
        name="pick-and-place",
        produces="PickAndPlace",
        parts=(
            # loose-support-event(?s, ?ev1, ?obj): before(?ev1, stopper(?s))
            loses_support("ev1", ("ev1", "before", "s.end"), prefer="latest"),
            # gain-support-event(?s, ?ev2, ?obj): after(?ev2, starter(?s)); before(?ev1, ?ev2)
            gains_support("ev2", ("ev2", "after", "s.start"), ("ev1", "before", "ev2")),
        ),
        span=("s", "ev1", "ev2"),
        expects=HELD,
        doc="Algorithm 1 of Bessler et al.: carrying motion; loss of support before its "
        "stopper, gain of support after its starter, loss before gain.",
    ),
    on_carrying(
        name="grasp",
        produces="Grasping",
        expects=(Expects("s.carried", "s.contact_part"),),
        doc="A carrying motion holds the object: the grasp spans it.",
    ),
    on_carrying(
        name="lift",
        produces="Lifting",
        parts=(loses_support("ev1", ("ev1", "within", "s")),),
        span=("s.start", "ev1"),
        expects=HELD,
        doc="The carried object loses support during the motion: from its start to lift-off.",
    ),
    on_carrying(
        name="place",
        produces="Placing",
        parts=(gains_support("ev2", ("ev2", "within", "s"), prefer="latest"),),
        span=("ev2", "s.end"),
        expects=HELD,
        doc="The carried object gains support during the motion: from set-down to its end.",
    ),
    on_flow(
        name="pouring",
        produces="Pouring",
        parts=(POURING_MOTION,),
        extras=("pour_target",),
        checks=("fluid_reaches_target",),
        span=("s",),
        expects=(
            Expects("s.fluid", "_pour_target.target", window="from-start"),
            Expects("s.fluid", "s.source"),
        ),
        doc="A fluid-flow situation that is the subgoal of a pouring motion and whose fluid "
        "reaches the pouring target.",
    ),
    on_flow(
        name="spilling-missed-target",
        produces="Spilling",
        parts=(POURING_MOTION,),
        extras=("pour_target",),
        checks=("fluid_misses_target",),
        span=("s",),
        expects=LANDING,
        doc="Pouring was intended but the fluid reached something other than the target.",
    ),
    on_flow(
        name="spilling-unintended",
        produces="Spilling",
        parts=(replace(POURING_MOTION, absent=True),),
        span=("s",),
        expects=LANDING,
        doc="Fluid flow that no pouring motion intends.",
    ),
    on_contact(
        name="flip",
        produces="Flipping",
        extras=("tool_work", "flip"),
        span=("s", "_flip.landed"),
        expects=WORKED,
        doc="A held tool lifts what it works on off its surface and the object lands back on "
        "that surface (the spatula turning the pancake over on the pancake maker).",
    ),
    on_contact(
        name="tool-use",
        produces="ToolUse",
        extras=("tool_work",),
        checks=("not_flipped",),
        span=("s",),
        expects=WORKED,
        doc="A held tool touching what it works on (`tooluse.WORK_CONTACTS`): the surface it "
        "strokes, a fluid or food mass, an object on that surface.",
    ),
    Rule(
        name="collision",
        produces="Collision",
        anchor_kind="event",
        anchor_types=("ContactEvent",),
        anchor_checks=("during_activity", "unexpected"),
        span=("s", "s.situation"),
        doc="A contact during an activity that no derived activity or motion expects "
        "(runs last: it looks at everything derived before it). It expects nothing itself.",
    ),
)
