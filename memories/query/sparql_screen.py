"""What a SPARQL query may do here, decided on a parser's own result, never on the query's text.

rdflib's SPARQL 1.1 parser reads the query (its grammar decodes `\\u` escapes, strings,
comments, escaped local names as the recommendation says) and its algebra translation resolves
every prefixed name and relative IRI to the IRI it denotes. The screen then walks that tree:

* the query must be a SELECT or an ASK (an update parses as one with `parseUpdate`: refused as
  an update; CONSTRUCT and DESCRIBE are refused by name);
* no `SERVICE` node anywhere (a pattern, an `EXISTS` inside a filter, a subquery): oxigraph
  would send an HTTP request to any address for it;
* every IRI the query names (FROM, patterns, functions, datatypes) has one of `IRI_SCHEMES`.

A query rdflib cannot parse is refused (`SparqlSyntaxError`) even if oxigraph would read it:
two parsers that disagree must never let a query through that the screen did not see. The
nesting of brackets is bounded before either parser runs (`MAX_NESTING`, `nesting_bound`) and
by rdflib's parser itself (`RECURSION_LIMIT`: a query nested deeper is refused), so a deep
query is a 400 and never a stack overflow in oxigraph. The worker that evaluates the query cannot open a socket anyway
(`memories.query.sandbox`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

#: IRI schemes a query may name; anything else (file:, ftp:, data:, ...) is refused
IRI_SCHEMES = ("http", "https", "urn", "tag", "mailto")
READ_FORMS = {"SelectQuery": "SELECT", "AskQuery": "ASK"}
OTHER_FORMS = {"ConstructQuery": "CONSTRUCT", "DescribeQuery": "DESCRIBE"}
#: brackets `{ ( [` a query may nest
MAX_NESTING = 64
#: Python frames rdflib's parser may take, set in the worker: 64 levels of the costliest
#: nesting (subqueries, ~40 frames a level) parse, and no kind of nesting parses past ~250
#: levels (a RecursionError, refused), far below what oxigraph's parser survives
RECURSION_LIMIT = 3_200
_OPEN = frozenset("{([")
_CLOSE = frozenset("})]")


class ScreenError(Exception):
    """Base of the screen's refusals; `kind` names the `memories.query.sparql` error to raise."""

    kind = "SparqlRefused"

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class Refused(ScreenError):
    kind = "SparqlRefused"


class Unparsable(ScreenError):
    kind = "SparqlSyntaxError"


def nesting_bound(text: str) -> int:
    """How deep the brackets of the text nest, strings and comments included: one linear pass
    before any parser, so the plain deep query (`{` ten thousand times) is refused at once. A
    closing bracket inside a string can hide a level from this count; the parser's own bound
    (`RECURSION_LIMIT`, set in the worker) holds for those."""
    depth = deepest = 0
    for char in text:
        if char in _OPEN:
            depth += 1
            deepest = max(deepest, depth)
        elif char in _CLOSE and depth:
            depth -= 1
    return deepest


def _nodes(tree: Any) -> Iterator[Any]:
    """Every node of rdflib's parse tree or algebra (CompValue, ParseResults, lists, terms),
    iteratively: the tree is as deep as the query nests."""
    from pyparsing import ParseResults

    stack, seen = [tree], set()
    while stack:
        node = stack.pop()
        if isinstance(node, (str, int, float, bool)) or node is None:
            if isinstance(node, str):
                yield node
            continue
        if id(node) in seen:
            continue
        seen.add(id(node))
        yield node
        if isinstance(node, Mapping):
            stack.extend(node.values())
        elif isinstance(node, (list, tuple, set, frozenset, ParseResults)):
            stack.extend(node)


def _name(node: Any) -> str:
    """The grammar rule of a CompValue (`ServiceGraphPattern`, `SelectQuery`, ...), else ''."""
    from rdflib.plugins.sparql.parserutils import CompValue

    return node.name if isinstance(node, CompValue) else ""


def _parse(text: str) -> Any:
    from pyparsing import ParseException
    from rdflib.plugins.sparql.parser import parseQuery, parseUpdate

    try:
        return parseQuery(text)
    except ParseException as exc:
        query_error = exc
    except RecursionError:
        raise Refused(f"the query nests too deeply (at most {MAX_NESTING} levels)") from None
    try:
        parseUpdate(text)
    except (ParseException, RecursionError):
        raise Unparsable(f"not a SPARQL 1.1 query: {query_error}") from None
    raise Refused("SPARQL updates are refused; this endpoint is read-only (SELECT or ASK)")


def _algebra(parsed: Any, prefixes: Mapping[str, str]) -> Any:
    from rdflib.plugins.sparql.algebra import translateQuery

    try:
        return translateQuery(parsed, initNs=dict(prefixes)).algebra
    except RecursionError:
        raise Refused(f"the query nests too deeply (at most {MAX_NESTING} levels)") from None
    except Exception as exc:  # noqa: BLE001 - rdflib raises plain Exceptions (an unknown prefix, ...)
        raise Unparsable(f"the query cannot be read: {exc}") from None


def _scheme(iri: str) -> str | None:
    head, colon, _ = iri.partition(":")
    if not colon or not head or not head[0].isascii() or not head[0].isalpha():
        return None
    ok = all(c.isascii() and (c.isalnum() or c in "+.-") for c in head)
    return head.lower() if ok else None


def _check_tree(tree: Any) -> None:
    from rdflib.term import Literal, URIRef

    for node in _nodes(tree):
        if "service" in _name(node).lower():
            raise Refused("SERVICE is not allowed: a query may only read its memory's graph")
        if isinstance(node, Literal) and node.datatype is not None:
            node = node.datatype
        if isinstance(node, URIRef):
            scheme = _scheme(str(node).strip())
            if scheme is not None and scheme not in IRI_SCHEMES:
                raise Refused(f"IRI <{node}> is not allowed: only {', '.join(IRI_SCHEMES)} IRIs name things here")


def screen(text: str, prefixes: Mapping[str, str]) -> str:
    """The form (SELECT or ASK) of an acceptable query, else a `ScreenError`."""
    if nesting_bound(text) > MAX_NESTING:
        raise Refused(f"the query nests brackets more than {MAX_NESTING} levels deep")
    parsed = _parse(text)
    body = parsed[1] if len(parsed) > 1 else None
    form = _name(body)
    if form in OTHER_FORMS:
        raise Refused(f"{OTHER_FORMS[form]} queries are not supported; use SELECT or ASK")
    if form not in READ_FORMS:
        raise Refused("expected a SPARQL SELECT or ASK query")
    _check_tree(parsed)  # the parse tree holds every IRI as written (a BASE, a prologue)
    _check_tree(_algebra(parsed, prefixes))  # the algebra every IRI resolved
    return READ_FORMS[form]
