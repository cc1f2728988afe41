"""Each object's role in the interactions a memory shows: the features of the role model.

What a key-frame recording (MANIAC: a dozen key frames per demonstration, contacts and segment
centroids) says about an object is not the shape of its distance curves but who touches it:
what the hand holds, what the held object touches, what rests on or in what. Per object, over
the memory's samples (its key frames, or its frames when it is sampled continuously; contacts
evaluated at those times by `touching.contact_mask`), as shares of the samples at which the
object is seen, so key frames and frames give comparable numbers:

* `held` — touched by an agent (a declared hand, or a body part: an arm can act);
* `held_touching` — held while touching another object (a tool in use, food carried onto a board);
* `acted_on` — not held, touching an object that is held (what a tool acts on);
* `acted_via` — not held, touching an object that something held acts on (what that rests on);
* `resting` — not held, touching an object that is not held either (resting on or in);
* `below` — of its contact samples with other objects, the share where it is the lower one;
* `ever_held`, `partners`, `held_partners`, `carriers` (objects touching it while it is not
  held), `first_held` (when first held, a share of the memory; 1 when never);
* where it has positions: `travel` and `displacement` (path length and net displacement over
  the scene's largest), `hand_distance` (mean distance to the nearest hand over the scene's
  median object distance, scale-free: MANIAC's pixel graphs are in scaled pixels),
  `height_rank` (0 the lowest object on average, 1 the highest) and `seen` (share of samples);
  without positions they take neutral values (0, 0, 1, 0.5, 1) and `SceneRoles.positions` is
  False, so a model trained with positions can refuse the memory (`abstain`).

`descriptors` say what the memory is like as a whole (the share of its pairs in contact, the most
objects held at once, how many objects): a model refuses a memory outside its training memories'
range of these (`role_model.RoleModel.memory_range_`).

`interactions(o)` counts the samples with any contact: an object that touches nothing and is
touched by nothing has no role to read (`no interaction`: the model abstains).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model import Memory
from parsers.spatial.timeline import build_scene, part_aliases
from parsers.spatial.tolerances import DEFAULT, tolerances_for
from parsers.spatial.touching import alias_contacts, contact_mask

DESCRIPTORS = ("contact_density", "held_at_once", "objects")
FEATURES = (
    "held",
    "held_touching",
    "acted_on",
    "acted_via",
    "resting",
    "below",
    "ever_held",
    "partners",
    "held_partners",
    "carriers",
    "first_held",
    "travel",
    "displacement",
    "hand_distance",
    "height_rank",
    "seen",
)


@dataclass
class SceneRoles:
    """What the role model sees of one memory."""

    memory_id: str
    objects: list[str]  # the objects answered for (not hands, not body parts)
    hands: list[str]
    types: dict[str, str | None]
    features: np.ndarray  # (len(objects), len(FEATURES))
    interactions: dict[str, int] = field(default_factory=dict)
    sampling: str = "continuous"
    contacts: int = 0  # object-level contact entries in the memory
    agents: list[str] = field(default_factory=list)  # hands and body parts that can hold
    positions: bool = False  # whether the position features were measured (else neutral values)
    descriptors: dict[str, float] = field(default_factory=dict)  # the memory's own (`DESCRIPTORS`)

    def row(self, obj: str) -> dict[str, float]:
        return dict(zip(FEATURES, map(float, self.features[self.objects.index(obj)]), strict=True))


def _agents(memory: Memory) -> tuple[list[str], set[str]]:
    from parsers.spatial.derive import body_parts, declared_hands

    hands = declared_hands(memory)
    return hands, set(hands) | set(body_parts(memory))


def _times(memory: Memory, contacts: list[dict[str, Any]], scene_t: np.ndarray) -> np.ndarray:
    """The samples: the geometry's times, else every contact's start, middle and end."""
    if scene_t.size:
        return scene_t
    ends = [v for c in contacts for a, b in c.get("intervals") or [] for v in (a, (a + b) / 2.0, b)]
    return np.unique(np.round(np.asarray(ends, float), 6))


def scene_roles(memory: Memory) -> SceneRoles:
    """Every object's role features (`FEATURES`), from its contacts and, where present, positions."""
    from parsers.spatial.contact_scene import memory_contacts

    objects_meta = memory.items("objects")
    aliases = part_aliases(objects_meta)
    types = {o["id"]: o.get("type") for o in objects_meta}
    hands, agents = _agents(memory)
    contacts = alias_contacts(memory_contacts(memory), aliases)
    tol = tolerances_for(memory, DEFAULT)
    scene = (
        build_scene(memory.geometry, up=tol.up, aliases=aliases, tol=tol.with_(smooth_frames=1))
        if memory.geometry
        else None
    )
    t = _times(memory, contacts, scene.t if scene is not None else np.zeros(0))
    ids = list(dict.fromkeys([*(scene.ids if scene is not None else []), *(o for c in contacts for o in c["objects"])]))
    nodes = [o for o in ids if o not in agents]
    sampling = str((memory.header.get("meta") or {}).get("sampling") or "continuous")
    if not nodes or t.size == 0:
        empty = np.zeros((len(nodes), len(FEATURES)))
        return SceneRoles(memory.id, nodes, hands, types, empty, sampling=sampling, positions=scene is not None)
    touch: dict[tuple[str, str], np.ndarray] = {}
    for c in contacts:
        a, b = c["objects"]
        m = contact_mask(t, c.get("intervals") or [])
        for key in ((a, b), (b, a)):
            touch[key] = touch.get(key, np.zeros(t.size, bool)) | m
    none = np.zeros(t.size, bool)

    def touching(a: str, b: str) -> np.ndarray:
        return touch.get((a, b), none)

    held = {o: np.any([touching(o, h) for h in agents], axis=0) if agents else none.copy() for o in nodes}
    centre, seen = _centres(scene, nodes, t)
    hand_centre = _centres(scene, hands, t)[0] if hands else None
    height = -centre[..., 1]  # canonical axes: y down
    rows = [
        _row(o, k, nodes, t, touching, held, centre, height, seen, hand_centre, scene is not None)
        for k, o in enumerate(nodes)
    ]
    feats = np.array([[r[f] for f in FEATURES] for r in rows], float)
    feats[:, FEATURES.index("height_rank")] = _rank(np.array([r["height_rank"] for r in rows]))  # 0.5 unknown
    interactions = {o: int(np.any([touching(o, x) for x in ids if x != o], axis=0).sum()) for o in nodes}
    present = [a for a in ids if a in agents]
    described = descriptors(ids, nodes, touching, held)
    return SceneRoles(
        memory.id,
        nodes,
        hands,
        types,
        feats,
        interactions,
        sampling,
        len(contacts),
        present,
        scene is not None,
        described,
    )


def descriptors(ids: list[str], nodes: list[str], touching: Any, held: dict[str, np.ndarray]) -> dict[str, float]:
    """What the memory is like as a whole (`DESCRIPTORS`): the mean share of its pairs in contact,
    the most objects held at once, and its number of objects (log)."""
    pairs = [(a, b) for i, a in enumerate(ids) for b in ids[i + 1 :]]
    density = float(np.mean([touching(a, b).mean() for a, b in pairs])) if pairs else 0.0
    at_once = float(np.sum([held[o] for o in nodes], axis=0).max()) if nodes else 0.0
    return {"contact_density": density, "held_at_once": at_once, "objects": float(np.log(max(len(nodes), 1)))}


def _centres(scene: Any, nodes: list[str], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centres (F, N, 3) NaN where absent, seen (F, N)) of the nodes at the samples."""
    out = np.full((t.size, len(nodes), 3), np.nan)
    if scene is None:
        return out, np.ones((t.size, len(nodes)), bool)
    centre = (scene.lo + scene.hi) / 2.0
    for k, o in enumerate(nodes):
        if o in scene.ids:
            out[:, k] = centre[:, scene.ids.index(o)]
    return out, ~np.isnan(out[..., 0])


def _rank(values: np.ndarray) -> np.ndarray:
    ok = ~np.isnan(values)
    out = np.full(values.shape, 0.5)
    if ok.sum() > 1:
        order = np.argsort(np.argsort(values[ok]))
        out[ok] = order / (ok.sum() - 1)
    return out


def _share(mask: np.ndarray, seen: np.ndarray) -> float:
    n = int(seen.sum())
    return float((mask & seen).sum() / n) if n else 0.0


def _row(
    o: str,
    k: int,
    nodes: list[str],
    t: np.ndarray,
    touching: Any,
    held: dict[str, np.ndarray],
    centre: np.ndarray,
    height: np.ndarray,
    seen: np.ndarray,
    hand_centre: np.ndarray | None,
    positions: bool,
) -> dict[str, float]:
    others = [x for x in nodes if x != o]
    seen_o = seen[:, k] | np.any([touching(o, x) for x in others] + [held[o]], axis=0)
    mine = held[o]
    any_other = np.any([touching(o, x) for x in others], axis=0) if others else np.zeros(t.size, bool)
    on_held = np.any([touching(o, x) & held[x] for x in others], axis=0) if others else np.zeros(t.size, bool)
    acted = {x: np.any([touching(x, y) & held[y] for y in nodes if y not in (x, o)], axis=0) for x in others}
    via = np.any([touching(o, x) & acted[x] for x in others], axis=0) if others else np.zeros(t.size, bool)
    rest = np.any([touching(o, x) & ~held[x] for x in others], axis=0) if others else np.zeros(t.size, bool)
    below = lower = 0
    for j, x in enumerate(nodes):
        if x == o:
            continue
        both = touching(o, x) & ~np.isnan(height[:, k]) & ~np.isnan(height[:, j])
        below += int(both.sum())
        lower += int((both & (height[:, k] < height[:, j])).sum())
    first = np.flatnonzero(mine)
    span = float(t[-1] - t[0]) or 1.0
    row = {
        "held": _share(mine, seen_o),
        "held_touching": _share(mine & any_other, seen_o),
        "acted_on": _share(~mine & on_held, seen_o),
        "acted_via": _share(~mine & ~on_held & via, seen_o),
        "resting": _share(~mine & rest, seen_o),
        "below": lower / below if below else 0.5,
        "ever_held": float(mine.any()),
        "partners": float(np.log1p(sum(touching(o, x).any() for x in others))),
        "held_partners": float(np.log1p(sum((touching(o, x) & mine).any() for x in others))),
        "carriers": float(np.log1p(sum((touching(o, x) & ~mine).any() for x in others))),
        "first_held": float((t[first[0]] - t[0]) / span) if first.size else 1.0,
        "travel": 0.0,
        "displacement": 0.0,
        "hand_distance": 1.0,
        "height_rank": float(np.nanmean(height[:, k])) if positions and seen[:, k].any() else float("nan"),  # ranked
        "seen": float(seen[:, k].mean()),
    }
    if positions:
        row.update(_motion(k, centre, seen, hand_centre))
    return row


def _motion(k: int, centre: np.ndarray, seen: np.ndarray, hand_centre: np.ndarray | None) -> dict[str, float]:
    """Travel, displacement and hand distance, each over a scale of the scene itself."""
    n = centre.shape[1]
    travel = np.zeros(n)
    net = np.zeros(n)
    for j in range(n):
        p = centre[seen[:, j], j]
        if len(p) > 1:
            travel[j] = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
            net[j] = float(np.linalg.norm(p[-1] - p[0]))
    mean = [centre[seen[:, j], j].mean(0) for j in range(n) if seen[:, j].any()]
    gaps = [float(np.linalg.norm(a - b)) for i, a in enumerate(mean) for b in mean[i + 1 :]]
    scale = float(np.median(gaps)) if gaps else 0.0
    hand_d = 1.0
    if hand_centre is not None and scale > 0:
        d = np.linalg.norm(hand_centre - centre[:, k][:, None, :], axis=2)
        d = np.where(np.isnan(d), np.inf, d).min(1)
        d = d[np.isfinite(d)]
        hand_d = float(d.mean() / scale) if d.size else 1.0
    return {
        "travel": float(travel[k] / travel.max()) if travel.max() > 0 else 0.0,
        "displacement": float(net[k] / net.max()) if net.max() > 0 else 0.0,
        "hand_distance": min(hand_d, 10.0),
    }
