"""Shell-style globs (`*`, `?`, `[…]`, `[!…]`) matched in time linear in the text.

`fnmatch` translates a pattern into a regular expression, and both the translation (a scan for
the closing `]` from every `[`) and the regex (backtracking over runs of `*`) can take time
quadratic or worse in the pattern: 21,000 `[` cost seconds per item filtered. Here a pattern is
read once into tokens, in one pass, and matched with the two-pointer method that backtracks only
to the last `*` seen: at most `len(tokens)` steps per character of the text. Patterns are bounded
(`MAX_PATTERN`, checked by the callers' schemas), so matching is linear in the text.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

#: longest glob a filter may give (the REST and JSON query schemas refuse longer ones, 422)
MAX_PATTERN = 256
STAR, ANY = "*", "?"


@dataclass(frozen=True)
class CharClass:
    """`[…]`: single characters and ranges, negated by a leading `!`."""

    chars: frozenset[str]
    ranges: tuple[tuple[str, str], ...]
    negated: bool

    def matches(self, c: str) -> bool:
        inside = c in self.chars or any(lo <= c <= hi for lo, hi in self.ranges)
        return inside != self.negated


Token = str | CharClass  # one literal character, STAR, ANY or a class


def _char_class(pattern: str, start: int) -> tuple[CharClass, int] | None:
    """The class opening at `pattern[start] == '['` and the index after it; None when no `]`
    closes it (the `[` is then a literal, as fnmatch reads it)."""
    i = start + 1
    negated = i < len(pattern) and pattern[i] == "!"
    i += negated
    first = i
    chars: set[str] = set()
    ranges: list[tuple[str, str]] = []
    while i < len(pattern):
        c = pattern[i]
        if c == "]" and i > first:
            return CharClass(frozenset(chars), tuple(ranges), negated), i + 1
        if i + 2 < len(pattern) and pattern[i + 1] == "-" and pattern[i + 2] != "]":
            ranges.append((c, pattern[i + 2]))
            i += 3
            continue
        chars.add(c)
        i += 1
    return None


@lru_cache(maxsize=256)
def tokens(pattern: str) -> tuple[Token, ...]:
    """The pattern read once, left to right; runs of `*` are one `*`. An unclosed `[` is
    literal, and so (like fnmatch) the scan for its `]` is not repeated for later `[`s."""
    out: list[Token] = []
    i, unclosed_from = 0, len(pattern) + 1
    while i < len(pattern):
        c = pattern[i]
        if c == "[" and i < unclosed_from:
            found = _char_class(pattern, i)
            if found is not None:
                out.append(found[0])
                i = found[1]
                continue
            unclosed_from = i  # no `]` after here: every later `[` is literal too
        if c == STAR and out and out[-1] == STAR:
            i += 1
            continue
        out.append(c)
        i += 1
    return tuple(out)


def _one(token: Token, c: str) -> bool:
    if isinstance(token, CharClass):
        return token.matches(c)
    return token == ANY or token == c


def matches(text: str, pattern: str) -> bool:
    """Whether the whole `text` matches the glob `pattern` (case as given)."""
    toks = tokens(pattern)
    t = p = 0
    star, star_t = -1, 0
    while t < len(text):
        if p < len(toks) and toks[p] != STAR and _one(toks[p], text[t]):
            t, p = t + 1, p + 1
        elif p < len(toks) and toks[p] == STAR:
            star, star_t = p, t
            p += 1
        elif star >= 0:
            star_t += 1
            t, p = star_t, star + 1
        else:
            return False
    while p < len(toks) and toks[p] == STAR:
        p += 1
    return p == len(toks)
