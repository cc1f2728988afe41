"""`robomemory` command line: serve, load, export, list, validate, migrate, token create|list|revoke."""

from __future__ import annotations

import ipaddress
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Column, Table

from memories.importers import Source, pair, source
from memories.store.base import MemoryExists
from memories.validation import InvalidMemory, Violation
from service import logs
from service.config import LogLevel, Settings

HELP = """robomemory: a knowledge base for robot episodic memories.

The embedded store lives in $ROBOMEMORY_DATA (default ./var); $ROBOMEMORY_STORE (or --store)
names another: a directory, sqlite:///dir or mongodb://host:27017/db. Every command takes --json."""

app = typer.Typer(help=HELP, no_args_is_help=True)
#: messages to stderr; never wrapped at 80 columns when piped (soft wrap), ids stay whole
console = Console(stderr=True, soft_wrap=True)
StoreOpt = Annotated[
    str | None,
    typer.Option("--store", help="store URL or directory (default: $ROBOMEMORY_STORE, else $ROBOMEMORY_DATA or ./var)"),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="print JSON on stdout instead of text")]
TimeOffsetOpt = Annotated[
    float | None,
    typer.Option(
        "--time-offset",
        help="seconds added to every pose time of the tf dump or bag given with a log, so that clocks that "
        "never overlap meet (without it such a pair is rejected, naming both spans)",
    ),
]
AllowDisjointOpt = Annotated[
    bool,
    typer.Option(
        "--allow-disjoint",
        help="store a narrative and poses (or events and declared times) that never overlap, with a warning",
    ),
]
SAMPLES = Path(__file__).resolve().parents[1] / "memories" / "samples"
token_app = typer.Typer(help="API tokens: authentication is on as soon as the store holds one.", no_args_is_help=True)
app.add_typer(token_app, name="token")


def _store(url: str | None):
    from memories.store import open_store

    return open_store(url or Settings().store_url())


def _emit(data: Any) -> None:
    sys.stdout.write(json.dumps(data, ensure_ascii=False) + "\n")


# --------------------------------------------------------------------------- what the paths are


@dataclass
class Job:
    """Paths that make one memory, their files (or why they cannot be read)."""

    paths: list[Path]
    source: Source | None = None
    error: Exception | None = None
    skip: str | None = None  # why nothing is loaded from these paths on their own

    @property
    def label(self) -> str:
        return " + ".join(map(str, self.paths))


def _job(path: Path) -> Job:
    if _metadata_of_a_log(path):
        return Job([path], skip="the metadata of the log beside it")
    if not path.exists():
        return Job([path], error=FileNotFoundError(f"{path}: no such file or directory"))
    try:
        return Job([path], source(path))
    except InvalidMemory as exc:
        return Job([path], error=exc)


def plan(paths: list[Path], separate: bool = False) -> list[Job]:
    """Which paths make one memory: an OWL log given with one tf dump or bag (openEASE's
    pairing) together, unless `separate`; every other path alone (a v1 JSON file, a log, a bag,
    a dump or bag folder)."""
    jobs = [_job(p) for p in paths]
    imports = [j for j in jobs if j.source is not None and j.source.formats]
    joined = None if separate else pair([j.source for j in imports])
    if joined is None:
        return jobs
    return [j for j in jobs if j not in imports] + [Job([p for j in imports for p in j.paths], joined)]


def _progress_bar():
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskProgressColumn, TextColumn

    return Progress(
        TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), MofNCompleteColumn(), console=console
    )


def _clock_options(time_offset: float | None, allow_disjoint: bool) -> dict[str, Any]:
    """The import's clock options (`memories.importers.clocks`), only those given."""
    return {k: v for k, v in (("time_offset", time_offset), ("allow_disjoint", allow_disjoint)) if v}


def _load_job(store, job: Job, replace: bool, topics: list[str], bar=None, **clock: Any) -> str:
    from service import pipeline

    assert job.source is not None
    options: dict[str, Any] = {"topics": topics} if topics else {}
    options.update(clock if job.source.formats else {})
    if bar is None or not job.source.formats:
        return pipeline.ingest_source(store, job.source, replace=replace, **options)
    task = bar.add_task(f"reading {', '.join(p.name for p in job.paths)}", total=None)

    def advance(n: int, total: int) -> None:
        bar.update(task, advance=n, total=total)

    try:
        return pipeline.ingest_source(store, job.source, replace=replace, progress=advance, **options)
    finally:
        bar.remove_task(task)


def load_samples(store) -> list[str]:
    """Load (or refresh) the bundled sample memories."""
    from service import pipeline

    return [pipeline.ingest_path(store, p, replace=True) for p in sorted(SAMPLES.glob("*.json"))]


def _metadata_of_a_log(path: Path) -> bool:
    return path.name.lower() == "metadata.xml" and any(path.parent.glob("*.owl"))


@app.callback()
def main(
    log_level: Annotated[LogLevel | None, typer.Option(help="default: $ROBOMEMORY_LOG_LEVEL or info")] = None,
    log_json: Annotated[bool | None, typer.Option("--log-json/--log-text", help="one JSON object per line")] = None,
) -> None:
    """Logging is configured here, once, for every command."""
    settings = Settings()
    logs.configure(log_level or settings.log_level, settings.log_json if log_json is None else log_json)


def is_loopback(host: str) -> bool:
    """Whether binding `host` serves this machine only."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def bootstrap_token(st, path: str) -> None:  # noqa: ANN001 - a Store
    """The first admin token, written to `path` (mode 600) for whoever may read that file."""
    from memories import tokens

    _, secret = tokens.create(st, "admin", name="bootstrap")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secret + "\n")
    console.print(f"the store held no token: wrote a new admin token to {target}")


@app.command()
def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    samples: Annotated[bool, typer.Option(help="load the bundled sample memories first")] = False,
    store: StoreOpt = None,
    workers: Annotated[
        int | None,
        typer.Option(min=1, help="server processes on the one store (default: $ROBOMEMORY_WORKERS or 1)"),
    ] = None,
) -> None:
    """Run the REST service (and dashboards) with uvicorn, in one process or `--workers N`.

    While the store holds no token, authentication is off: the service then serves this machine
    only and refuses to bind any other address."""
    import logging
    import os

    import uvicorn

    from memories import tokens
    from service.app import create_app
    from service.timeouts import header_timeout_protocol

    settings = Settings()
    if store:
        settings.store = store
    workers = workers or settings.workers
    st = _store(settings.store_url())
    if not tokens.tokens(st) and settings.bootstrap_token_file:
        bootstrap_token(st, settings.bootstrap_token_file)
    if not tokens.tokens(st):
        if not is_loopback(host):
            console.print(
                f"[red]refusing to serve on {host}:[/red] the store holds no token, so authentication is off; "
                "create one first (`robomemory token create --role admin`) or bind 127.0.0.1"
            )
            raise typer.Exit(2)
        console.print(f"authentication is off (the store holds no token): serving open on {host} only")
    if samples:
        ids = load_samples(st)
        console.print(f"loaded {len(ids)} sample memories: {', '.join(ids)}")
    level = logging.getLevelName(logging.getLogger().level).lower()
    if workers == 1:
        uvicorn.run(
            create_app(settings, st),
            host=host,
            port=port,
            log_config=None,
            log_level=level,
            http=header_timeout_protocol(settings.header_timeout),
        )
        return
    header_timeout_protocol(settings.header_timeout)  # fail closed here, not in each worker
    st.close()
    # each worker process builds its own app from the environment (service.app.worker_app)
    os.environ.update({"ROBOMEMORY_STORE": settings.store_url(), "ROBOMEMORY_LOG_LEVEL": level})
    os.environ["ROBOMEMORY_LOG_JSON"] = "true" if logs.json_lines() else "false"
    uvicorn.run(
        "service.app:worker_app",
        factory=True,
        workers=workers,
        host=host,
        port=port,
        log_config=None,
        log_level=level,
        http="service.timeouts:WorkerProtocol",
    )


@app.command()
def samples(store: StoreOpt = None) -> None:
    """Load (or refresh) the bundled sample memories."""
    ids = load_samples(_store(store))
    console.print(f"loaded {len(ids)} sample memories: {', '.join(ids)}")


@app.command()
def load(
    files: Annotated[
        list[Path],
        typer.Argument(
            help="v1 JSON files, ROS bags (.bag, ROS 2 folders, .mcap), KnowRob .owl logs, mongodump "
            "folders or tf.bson files, MANIAC GraphML files or trees of them; an .owl log given with its "
            "tf dump or bag makes one memory"
        ),
    ],
    replace: Annotated[bool, typer.Option(help="overwrite a memory stored with the same id")] = False,
    topic: Annotated[
        list[str] | None, typer.Option("--topic", help="ROS bags: an extra pose topic, TOPIC or TOPIC=FRAME (repeat)")
    ] = None,
    separate: Annotated[bool, typer.Option(help="never join an OWL log and a tf source into one memory")] = False,
    time_offset: TimeOffsetOpt = None,
    allow_disjoint: AllowDisjointOpt = False,
    store: StoreOpt = None,
    json_out: JsonOpt = False,
) -> None:
    """Validate, derive and store memories (all or nothing per memory; a tree of MANIAC
    demonstrations is one memory per GraphML.xml). A KnowRob log takes the metadata.xml beside
    it (agent, experiment, times); that file is not loaded on its own."""
    from memories.importers import expand

    st = _store(store)
    results: list[dict[str, Any]] = []
    jobs = plan([p for f in files for p in expand(f)], separate)
    bar = None if json_out else _progress_bar()
    if bar is not None:
        bar.start()
        overall = bar.add_task("loading", total=len(jobs))
    for job in jobs:
        label, group = job.label, job.paths
        if job.skip is not None:
            results.append({"paths": [str(p) for p in group], "status": "skipped", "reason": job.skip})
            if not json_out:
                console.print(f"[dim]skipped[/dim] {label}: {job.skip}", highlight=False)
            if bar is not None:
                bar.advance(overall)
            continue
        try:
            if job.error is not None:
                raise job.error
            memory_id = _load_job(st, job, replace, topic or [], bar, **_clock_options(time_offset, allow_disjoint))
            warned = ((st.header(memory_id) or {}).get("meta") or {}).get("clock_warnings") or []
            results.append(
                {
                    "paths": [str(p) for p in group],
                    "id": memory_id,
                    "status": "stored",
                    **({"warnings": warned} if warned else {}),
                }
            )
            if not json_out:
                console.print(f"[green]stored[/green] {label} -> {memory_id}", highlight=False)
                for w in warned:
                    console.print(f"[yellow]warning[/yellow] {label}: {w}", highlight=False)
        except MemoryExists as exc:
            mid = exc.args[0]
            results.append(
                {
                    "paths": [str(p) for p in group],
                    "id": mid,
                    "status": "exists",
                    "errors": [{"pointer": "/memory/id", "detail": f"already stored as {mid}; use --replace"}],
                }
            )
            if not json_out:
                console.print(
                    f"[yellow]not stored[/yellow] {label}: already stored as {mid}; use --replace", highlight=False
                )
        except InvalidMemory as exc:
            results.append(
                {
                    "paths": [str(p) for p in group],
                    "status": "rejected",
                    "title": exc.title,
                    "errors": [p.as_dict() for p in exc.problems],
                }
            )
            if not json_out:
                console.print(f"[red]rejected[/red] {label}: {exc}", highlight=False)
        except Exception as exc:  # noqa: BLE001 - report and go on with the next file
            results.append(
                {
                    "paths": [str(p) for p in group],
                    "status": "failed",
                    "errors": [{"pointer": "", "detail": f"{type(exc).__name__}: {exc}"}],
                }
            )
            if not json_out:
                console.print(f"[red]failed[/red] {label}: {type(exc).__name__}: {exc}", highlight=False)
        if bar is not None:
            bar.advance(overall)
    if bar is not None:
        bar.stop()
    if json_out:
        _emit(results)
    raise typer.Exit(0 if all(r["status"] in ("stored", "skipped") for r in results) else 1)


@app.command()
def export(memory_id: str, store: StoreOpt = None, json_out: JsonOpt = False) -> None:
    """Print a memory as v1 JSON (it is JSON already; --json is accepted for symmetry)."""
    from memories.export import to_v1

    st = _store(store)
    if not st.has_memory(memory_id):
        if json_out:
            _emit({"status": "missing", "errors": [{"pointer": "", "detail": f"no memory {memory_id!r}"}]})
        else:
            console.print(f"[red]no memory {memory_id!r}[/red] (`robomemory list` shows the stored ones)")
        raise typer.Exit(1)
    _emit(to_v1(st.load_memory(memory_id)))


@app.command("list")
def list_memories(store: StoreOpt = None, json_out: JsonOpt = False) -> None:
    """List stored memories (times in UTC, rounded to ms; --json keeps full precision)."""
    from memories.store.base import MemoryFilter
    from memories.times import format_duration, format_time

    heads, total = _store(store).list_headers(MemoryFilter(), 0, 10**6)
    if json_out:
        keys = ("id", "name", "agent", "environment", "start", "end", "time_origin", "counts", "stored_at")
        _emit({"items": [{k: h.get(k) for k in keys} for h in heads], "total": total})
        return
    width = max([len(h["id"]) for h in heads] + [2])
    table = Table("name", "agent", "environment", "start", "duration", "actions", "failures", "frames")
    # the id is what `export ID` takes: never truncate or wrap it, however narrow the terminal
    table.columns.insert(0, Column("id", no_wrap=True, min_width=width, overflow="ignore"))
    for h in heads:
        c = h["counts"]
        origin = h.get("time_origin") or "unix"
        frames = len({s["key"] for s in h.get("series", []) if s.get("kind") == "pose"})
        table.add_row(
            h["id"],
            h["name"],
            h.get("agent") or "–",
            h.get("environment") or "–",
            format_time(h["start"], origin),
            format_duration(h["end"] - h["start"]),
            str(c.get("actions", 0)),
            str(c.get("failures", 0)),
            str(frames),
        )
    # piped output (scripts, CI logs) has no terminal width; rich would squash it to 80 columns
    Console(width=None if sys.stdout.isatty() else 1000).print(table)
    console.print(f"{total} memories")


def _parse_offline(paths: list[Path], **clock: Any):
    """Validate files without storing them, through the same pipeline as `load`, so `validate`
    accepts exactly what `load` accepts (and names the same id)."""
    from service import pipeline

    jobs = [j for j in plan(paths) if j.skip is None]
    if len(jobs) != 1:
        raise InvalidMemory(
            [Violation("", f"{len(jobs)} memories given: validate takes one path, or an OWL log with its tf")],
            "One memory at a time",
        )
    (job,) = jobs
    if job.error is not None:
        raise job.error
    return pipeline.prepared(job.source, **(clock if job.source.formats else {}))


def _counts(memory) -> dict[str, int]:
    counts = {k: len(memory.doc[k]) for k in memory.doc if isinstance(memory.doc[k], list) and memory.doc[k]}
    counts.pop("poses", None)
    if memory.poses:
        counts["frames"] = len({s.frame for s in memory.poses})
        counts["pose_samples"] = sum(len(s.t) for s in memory.poses)
    if memory.geometry:
        counts["geometry_samples"] = sum(len(g.t) for g in memory.geometry)
    return counts


@app.command()
def validate(
    files: Annotated[list[Path], typer.Argument(help="a file, a bag or dump folder, or an OWL log with its tf")],
    store: Annotated[
        str | None, typer.Option("--store", help="also say whether the memory's id is stored there already")
    ] = None,
    time_offset: TimeOffsetOpt = None,
    allow_disjoint: AllowDisjointOpt = False,
    json_out: JsonOpt = False,
) -> None:
    """Check files offline and count what `load` would store. Nothing is stored."""
    label = " + ".join(map(str, files))
    missing = [f for f in files if not f.exists()]
    if missing:
        if json_out:
            _emit({"valid": False, "errors": [{"pointer": "", "detail": f"{missing[0]}: no such file or directory"}]})
        else:
            typer.echo(f"{missing[0]}: no such file or directory", err=True)
        raise typer.Exit(2)
    try:
        memory = _parse_offline(files, **_clock_options(time_offset, allow_disjoint))
    except InvalidMemory as exc:
        if json_out:
            _emit({"valid": False, "title": exc.title, "errors": [p.as_dict() for p in exc.problems]})
        else:
            for p in exc.problems:
                typer.echo(f"{label}: {p.pointer or '/'}: {p.message}")
        raise typer.Exit(1) from None
    counts = _counts(memory)
    stored = _store(store).has_memory(memory.id) if store is not None else None
    warned = (memory.doc["memory"].get("meta") or {}).get("clock_warnings") or []
    if json_out:
        _emit(
            {
                "valid": True,
                "id": memory.id,
                "name": memory.doc["memory"]["name"],
                "counts": counts,
                **({"stored": stored} if stored is not None else {}),
                **({"warnings": warned} if warned else {}),
            }
        )
        return
    summary = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in counts.items()) or "nothing"
    typer.echo(f"{label}: valid, would import {summary} (items: {sum(counts.values())})")
    for w in warned:
        typer.echo(f"{label}: warning: {w}")
    if stored is not None:
        typer.echo(f"{label}: memory {memory.id!r} {'is stored already (load --replace)' if stored else 'is new'}")


@app.command()
def migrate(store: StoreOpt = None) -> None:
    """Bring a store written by an older version up to date (in place; old data stays readable)."""
    from service import affordances, esec, model_owners  # noqa: F401 - they declare their model collections

    opened = _store(store)
    done = opened.migrate() + model_owners.migrate(opened)
    for step in done:
        typer.echo(f"migrated: {step}")
    typer.echo("the store is up to date" if not done else f"{len(done)} migration steps done")


def _comma(values: list[str] | None) -> list[str] | None:
    if values is None:
        return None
    return [v.strip() for value in values for v in value.split(",") if v.strip()]


@token_app.command("create")
def token_create(
    role: Annotated[str, typer.Option("--role", help="reader (queries), writer (+uploads), admin (+deletes, tokens)")],
    memories: Annotated[
        list[str] | None, typer.Option("--memories", help="only these memory ids (repeat or comma list)")
    ] = None,
    group: Annotated[
        str | None, typer.Option(help="share private memories with the tokens of this group (default: its own)")
    ] = None,
    name: Annotated[str | None, typer.Option(help="a note on what the token is for")] = None,
    store: StoreOpt = None,
) -> None:
    """Create a token; its secret is printed on the last line, once (only a hash is kept)."""
    from memories import tokens

    try:
        token, secret = tokens.create(_store(store), role, memories=_comma(memories), group=group, name=name)
    except tokens.TokenError as exc:
        console.print(f"[red]{exc}[/red]")
        raise typer.Exit(2) from None
    scope = ", ".join(sorted(token.memories)) if token.memories is not None else "all its group may see"
    console.print(f"created {token.role} token {token.id} (group {token.group}; memories: {scope})")
    typer.echo(secret)


@token_app.command("list")
def token_list(store: StoreOpt = None) -> None:
    """The store's tokens (ids, roles, groups; never secrets)."""
    from memories import tokens

    table = Table("id", "role", "group", "memories", "name", "created")
    found = tokens.tokens(_store(store))
    for t in found:
        scope = "*" if t.memories is None else ",".join(sorted(t.memories))
        table.add_row(t.id, t.role, t.group, scope, t.name or "", t.created)
    Console(width=None if sys.stdout.isatty() else 200).print(table)
    console.print(f"{len(found)} tokens" + ("" if found else " (authentication is off)"))


@token_app.command("revoke")
def token_revoke(token_id: str, store: StoreOpt = None) -> None:
    """Revoke a token: refused from the next request on, by every server on this store."""
    from memories import tokens

    if not tokens.revoke(_store(store), token_id):
        console.print(f"[red]no token {token_id!r}[/red]")
        raise typer.Exit(1)
    console.print(f"revoked {token_id}")


if __name__ == "__main__":
    app()
