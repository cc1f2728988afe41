"""Registry of relation calculi (QSRlib-style): name -> function filling a shared context.

A calculus reads what earlier ones produced (`ctx["touching"]`, `ctx["neighbours"]`, …) and adds
its own arrays. Adding a relation family is one module plus one `register` line at the bottom.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from parsers.spatial import dynamic as _dynamic
from parsers.spatial import static as _static
from parsers.spatial import touching as _touching

Context = dict[str, Any]
Calculus = Callable[[Context], None]

CALCULI: dict[str, Calculus] = {}


def register(name: str, fn: Calculus) -> Calculus:
    CALCULI[name] = fn
    return fn


def _touching_calculus(ctx: Context) -> None:
    scene, tol = ctx["scene"], ctx["tol"]
    gap = _touching.aabb_gap(scene.lo, scene.hi)
    ctx["gap"] = gap
    ctx["touching"] = _touching.touching(scene, tol, ctx.get("contacts", ()), gap)
    dist = _dynamic.pair_distance(scene.centre)
    ctx["distance"] = dist
    ctx["neighbours"] = (dist <= tol.neighbour) | (ctx["touching"] == _touching.T)


def _static_calculus(ctx: Context) -> None:
    scene = ctx["scene"]
    codes, holds = _static.main_relation(
        scene.lo, scene.hi, ctx["touching"], ctx["neighbours"], ctx["tol"]
    )
    ctx["static"], ctx["static_holds"] = codes, holds


def _between_calculus(ctx: Context) -> None:
    scene = ctx["scene"]
    valid = ctx["touching"] > 0
    bw = _static.between(scene.lo, scene.hi)
    ctx["between"] = bw & valid[:, :, :, None] & valid[:, :, None, :]


def _dynamic_calculus(ctx: Context) -> None:
    scene = ctx["scene"]
    ctx["dynamic"] = _dynamic.dynamic(
        scene.centre,
        scene.t,
        ctx["touching"],
        ctx["neighbours"],
        ctx["tol"],
        scene.fps,
        ctx.get("distance"),
    )


register("touching", _touching_calculus)
register("static", _static_calculus)
register("dynamic", _dynamic_calculus)
register("between", _between_calculus)

DEFAULT_CALCULI = ("touching", "static", "dynamic")
