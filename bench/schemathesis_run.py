"""The long schemathesis runs over the service's own OpenAPI spec.

Two runs, one process each, on a store holding the sample memories and one admin token:

1. schemathesis' own CLI against `robomemory serve` over HTTP with `--checks all` (every check:
   server errors, declared statuses, content types, headers and schemas, negative data refused
   and positive data accepted, unsupported methods answered 405 with `Allow`, ignored auth, ...),
   every phase the time allows; failures counted by check from its NDJSON report;
2. the in-process run of `tests/spec_conformance.py` (many examples per operation, with the
   token and without).

    python bench/schemathesis_run.py                   # 100 examples, CLI budget 600 s
    python bench/schemathesis_run.py --quick           # <= 60 s: the CLI run only, 15 s budget

Ends with one line of key=value figures: `cli_failures=` (all kinds), `spec_failures=` (the kinds
the spec must never show: undeclared statuses, content types or headers, 405 without `Allow`,
schema-invalid input accepted, ignored auth, server errors; the run fails on any),
`content_refusals=` (schema-valid input refused for its content, see `CONTENT_KIND`), one
`cli_<check>=` per failing check, then the in-process run's. Before it, on stderr, one
`content refusal: OPERATION STATUS TITLE POINTER: N` line per kind of refusal.

The service it runs is this checkout's (`PYTHONPATH`), whichever checkout the virtualenv was
installed from.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
REPO = Path(__file__).resolve().parents[1]
sys.path[0] = str(REPO)

from tests.processes import running_service  # noqa: E402
from tests.spec_conformance import Outcome, run, served  # noqa: E402

BIN = Path(sys.executable).parent
#: the kinds of failure the spec must never show (the OpenAPI faults): the run fails on any
SPEC_KINDS = (
    "status_code_conformance",
    "content_type_conformance",
    "response_headers_conformance",
    "response_schema_conformance",
    "unsupported_method",
    "allow_header_conformance",
    "negative_data_rejection",
    "ignored_auth",
    "not_a_server_error",
)
#: schema-valid input refused: counted apart (`content_refusals=`, printed by kind), since what
#: remains of it is content a JSON Schema cannot state (SPARQL grammar, a window's end before its
#: start, an uploaded file's bytes, counts matching across an ESEC's blocks); what a schema can
#: state (configured bounds, required and exclusive members) the spec declares, and
#: tests/test_spec_answers.py holds each declaration to the server's refusal
CONTENT_KIND = "positive_data_acceptance"


def this_checkout(env: dict[str, str]) -> dict[str, str]:
    """`env` whose Python imports the service from this checkout, not the venv's installed one."""
    return {**env, "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)}


def cli(*args: str, store: Path) -> str:
    env = this_checkout({**os.environ, "LOG_LEVEL": "warning"})
    env.pop("ROBOMEMORY_STORE", None)
    command = [str(BIN / "robomemory"), *args, "--store", str(store)]
    out = subprocess.run(command, env=env, capture_output=True, text=True)
    out.check_returncode()
    return out.stdout


def refusal_kind(interaction: dict) -> str:
    """What a refusal was for: its status, problem title and first pointer (`422 Invalid query
    /sparql`), from the recorded response (its body base64 in the report)."""
    response = interaction.get("response") or {}
    content = response.get("content") or {}
    try:
        problem = json.loads(base64.b64decode(content.get("$base64", "")) if isinstance(content, dict) else content)
    except ValueError:
        problem = {}
    if not isinstance(problem, dict):
        problem = {}
    errors = problem.get("errors") or [{}]
    pointer = errors[0].get("pointer", "") if isinstance(errors[0], dict) else ""
    return f"{response.get('status_code', '?')} {problem.get('title', '?')} {pointer}".strip()


def failures_by_check(report: Path) -> tuple[Counter, int, list[str], Counter]:
    """(failures per check, test cases run, one line per distinct failure, content refusals by
    kind) from the NDJSON events."""
    kinds: Counter = Counter()
    refusals: Counter = Counter()
    cases, lines = 0, []
    seen = set()
    if not report.exists():
        return kinds, cases, ["no report was written"], refusals
    for raw in report.read_text().splitlines():
        event = json.loads(raw)
        scenario = event.get("ScenarioFinished") or {}
        recorder = scenario.get("recorder") or {}
        cases += len(recorder.get("cases") or {})
        operation = recorder.get("label") or "?"
        for case_id, checks in (recorder.get("checks") or {}).items():
            for check in checks:
                if str(check.get("status")).lower() != "failure":
                    continue
                name = check.get("name", "?")
                failure = (check.get("failure_info") or {}).get("failure") or {}
                key = (operation, name, failure.get("title") or "")
                if key in seen:
                    continue
                seen.add(key)
                kinds[name] += 1
                interaction = (recorder.get("interactions") or {}).get(case_id) or {}
                why = refusal_kind(interaction)
                if name == CONTENT_KIND:
                    refusals[f"{operation} {why}"] += 1
                case = ((recorder.get("cases") or {}).get(case_id) or {}).get("value") or {}
                sent = {k: case.get(k) for k in ("query", "path_parameters", "body") if case.get(k)}
                message = " ".join(str(failure.get("message") or "").split())[:300]
                lines.append(f"{operation}: {name}: {why}: {message} sent={json.dumps(sent, default=str)[:300]}")
    return kinds, cases, lines, refusals


def schemathesis_cli(
    store: Path, token: str, examples: int, budget: float, workers: int
) -> tuple[Counter, int, list, Counter]:
    env = this_checkout({**os.environ, "LOG_LEVEL": "warning", "ROBOMEMORY_RATE_LIMIT": "10000000"})
    env["ROBOMEMORY_QUERY_TIMEOUT"] = env["ROBOMEMORY_SPARQL_TIMEOUT"] = "5"
    env.pop("ROBOMEMORY_STORE", None)
    command = [str(BIN / "robomemory"), "serve", "--store", str(store)]
    with running_service(command, env) as (base, _), tempfile.TemporaryDirectory() as reports:
        report = Path(reports) / "events.ndjson"
        st = [
            str(BIN / "schemathesis"),
            "run",
            f"{base}/openapi.json",
            "--checks",
            "all",
            "--max-examples",
            str(examples),
            "--max-time",
            str(int(budget)),
            "--workers",
            str(workers),
            "--header",
            f"Authorization: Bearer {token}",
            "--exclude-path-regex",
            "/(consistency|derive)$",
            "--wait-for-schema",
            "120",
            "--request-timeout",
            "30",
            "--suppress-health-check",
            "all",
            "--report",
            "ndjson",
            "--report-ndjson-path",
            str(report),
            "--no-color",
        ]
        out = subprocess.run(st, capture_output=True, text=True, timeout=budget + 300, cwd=reports)  # its cache there
        kinds, cases, lines, refusals = failures_by_check(report)
        if out.returncode not in (0, 1):
            lines.append(f"schemathesis exited {out.returncode}: {out.stderr[-2000:]}")
        return kinds, cases, lines, refusals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=100, help="generated requests per operation")
    parser.add_argument("--budget", type=float, default=600.0, help="seconds for the CLI run")
    parser.add_argument("--quick", action="store_true", help="a few examples, <= 60 s in all")
    args = parser.parse_args()
    examples, budget, inproc = (2, 15.0, 0) if args.quick else (args.examples, args.budget, args.examples)
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="rm-schemathesis-") as tmp:
        store = Path(tmp) / "store"
        cli("samples", store=store)
        token = cli("token", "create", "--role", "admin", store=store).strip().splitlines()[-1]
        kinds, cases, lines, refusals = schemathesis_cli(store, token, examples, budget, 2)
        outcome = Outcome()
        if inproc:  # the suite's run with many examples (the quick run leaves it to the suite)
            with served(Path(tmp) / "inproc") as (app, admin):
                outcome = run(app, admin, inproc, seed=None)
    for line in [*lines, *outcome.failures]:
        print(line, file=sys.stderr)
    for kind, n in sorted(refusals.items()):  # what no schema states: SPARQL grammar, windows, file bytes
        print(f"content refusal: {kind}: {n}", file=sys.stderr)
    spec = sum(kinds[k] for k in SPEC_KINDS)
    content = kinds[CONTENT_KIND]
    per_check = " ".join(f"cli_{k}={n}" for k, n in sorted(kinds.items()))
    server_errors = sum(n for s, n in outcome.statuses.items() if s >= 500)
    inproc = (
        f"inproc_operations={outcome.operations} inproc_requests={outcome.requests} "
        f"inproc_server_errors={server_errors} inproc_failures={len(outcome.failures)}"
    )
    head = f"cli_cases={cases} cli_failures={sum(kinds.values())} spec_failures={spec} content_refusals={content}"
    print(" ".join(x for x in (head, per_check, inproc, f"seconds={time.monotonic() - started:.0f}") if x))
    sys.exit(1 if spec or outcome.failures else 0)


if __name__ == "__main__":
    main()
