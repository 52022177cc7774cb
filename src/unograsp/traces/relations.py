"""NLP relation finder: what ``re.findall`` of the relation regex finds, in linear time.

The relation regexes of spec §5 have the form ``NAME C ANCHOR NAME C`` where
``NAME`` is a lazy run of non-newline characters (``(.+?)``, or at most 200
of them in the strict form) and ``C`` is ``\\s+at\\s+\\(x,\\s*y\\)``. Run by
the regex engine, every start position scans ahead to the end of its line,
so one long line of junk costs minutes. Only the coordinates are used, so
this module finds the same matches from the ``C`` occurrences instead:

* ``C`` matches at every position of a whitespace run directly followed by
  ``at (x, y)`` and nowhere else, so its match positions are intervals,
  one per ``at (x, y)`` (found once, by a forward scan).
* The second name ends at the first ``C`` position after its start, and the
  whitespace before it is backtracked over exactly as the engine would.
* A match starts at the scan position unless a newline (or, strict, the
  200-character bound) forces a later start.

The tests compare it with the regex on many random short strings.
"""

from __future__ import annotations

import re
from bisect import bisect_left, bisect_right

_NUM = r"([\d\.]+)"
# Eight whitespace characters in a row; written out, as the engine then skips to each
# whitespace character directly (a third faster than \s{8} on the messy case's parts).
_LONG_SPACE = re.compile(r"\s" * 8)


class RelationFinder:
    """Finds ``(x1, y1, x2, y2)`` of every relation in a text.

    Args:
        anchor: the regex between the two ``C`` parts, e.g. ``\\s+is occluded by``,
            followed by the whitespace before the second name.
        flags: regex flags of the relation (IGNORECASE in both protocols).
        name_max: the most characters a name may have (None: unbounded).
    """

    def __init__(self, anchor: str, flags: int, name_max: int | None = None) -> None:
        # "at (x, y)" without the whitespace before it; that run is measured by hand.
        self._at = re.compile(rf"at\s+\({_NUM},\s*{_NUM}\)", flags)
        self._anchor = re.compile(anchor, flags)
        self._name_max = name_max
        # The relation from its first "at": the regex without the lazy first name,
        # which is what makes the reference regex quadratic (see findall).
        self._from_at = re.compile(rf"(?<=\s)at\s+\({_NUM},\s*{_NUM}\){anchor}\s+.+?\s+at\s+\({_NUM},\s*{_NUM}\)",
                                   flags)

    def findall(self, text: str) -> list[tuple[str, str, str, str]]:
        """The coordinate groups of every non-overlapping relation, left to right.

        The common text (the Path parts of real outputs, newlines included)
        is read by one regex that starts at the first "at": the reference
        regex's match ends at the same tail, because its first name can
        always start somewhere after the scan position. On the line of the
        scan position when no newline lies before the whitespace run ahead
        of "at"; else just after the last such newline, where a character
        that is no whitespace follows (the run would begin earlier
        otherwise). Only a run that reaches back to the scan position leaves
        that in doubt: there the general scan below decides, as it does for
        the strict form's bounded names. Without a run of 8 whitespace
        characters that regex is linear.
        """
        if self._name_max is None and _LONG_SPACE.search(text) is None:
            found, pos = [], 0
            for m in self._from_at.finditer(text):
                at = run = m.start()
                while run > pos and text[run - 1].isspace():
                    run -= 1
                if at - 1 <= pos or (run <= pos and "\n" in text[pos:at]):
                    break  # no room for the first name, or a newline may take it: the general scan decides
                found.append(m.groups())
                pos = m.end()
            else:
                return found
        return self._findall(text)

    def _findall(self, text: str) -> list[tuple[str, str, str, str]]:
        coords = _Coords(text, self._at)
        if len(coords.starts) < 2:
            return []
        newlines = [m.start() for m in re.finditer("\n", text)]
        # The intervals at which the whole tail "C ANCHOR NAME C" matches, and where it ends.
        tails = _Intervals()  # where the whole tail "C ANCHOR NAME C" matches
        pairs = []  # per tail: (index of its first C, index of its second C)
        for i in range(len(coords.starts)):
            j = self._second(text, coords, i, newlines)
            if j is not None:
                tails.add(coords.starts[i], coords.stops[i])
                pairs.append((i, j))
        found = []
        pos, n = 0, len(text)
        while pos < n:
            hit = tails.first(pos + 1)  # the first name has at least one character
            if hit is None:
                break
            a, k = hit
            lo = pos
            nl = bisect_left(newlines, a) - 1  # the last newline before a
            if nl >= 0 and newlines[nl] >= pos:
                lo = newlines[nl] + 1
            if self._name_max is not None:
                lo = max(lo, a - self._name_max)
            if lo > pos:
                pos = lo  # no start before lo can reach a tail
                continue
            i, j = pairs[k]
            found.append((coords.xs[i], coords.ys[i], coords.xs[j], coords.ys[j]))
            pos = coords.ends[j]
        return found

    def first_coords(self, text: str) -> tuple[str, str] | None:
        """The groups of ``re.search(r"\\s+at\\s+\\(x,\\s*y\\)", text)`` (same flags), or None.

        The regex would rescan a long whitespace run from each of its
        positions; an ``at (x, y)`` with whitespace before it is the same match.
        """
        for m in self._at.finditer(text):
            if m.start() > 0 and text[m.start() - 1].isspace():
                return m.group(1), m.group(2)
        return None

    def _second(self, text: str, coords: "_Coords", i: int, newlines: list[int]) -> int | None:
        """Index of the ``C`` that ends the relation whose first ``C`` is interval ``i``, or None."""
        m = self._anchor.match(text, coords.ends[i])
        if m is None:
            return None
        e = m.end()
        run = e
        while run < len(text) and text[run].isspace():
            run += 1
        # The engine's \s+ before the name gives back one character at a time.
        for n0 in range(run, e, -1):
            if n0 >= len(text) or text[n0] == "\n":
                continue
            hit = coords.first(n0 + 1)
            if hit is None:
                continue
            b, j = hit
            nl = bisect_left(newlines, n0)
            if nl < len(newlines) and newlines[nl] < b:
                continue
            if self._name_max is not None and b - n0 > self._name_max:
                continue
            return j
        return None


class _Intervals:
    """Sorted, disjoint half-open intervals ``[starts[k], stops[k])``, added left to right."""

    def __init__(self) -> None:
        self.starts: list[int] = []
        self.stops: list[int] = []

    def add(self, start: int, stop: int) -> None:
        self.starts.append(start)
        self.stops.append(stop)

    def first(self, p: int) -> tuple[int, int] | None:
        """The smallest position ``>= p`` inside an interval, and the interval's index."""
        k = bisect_right(self.starts, p) - 1
        if k >= 0 and p < self.stops[k]:
            return p, k
        k += 1
        if k < len(self.starts):
            return self.starts[k], k
        return None


class _Coords(_Intervals):
    """Where ``\\s+at\\s+\\(x,\\s*y\\)`` matches in a text: one interval per ``at (x, y)``.

    Interval ``i`` is the whitespace run before ``at``; its match ends at
    ``ends[i]`` and reads ``(xs[i], ys[i])``.
    """

    def __init__(self, text: str, at_re: re.Pattern) -> None:
        super().__init__()
        self.ends: list[int] = []
        self.xs: list[str] = []
        self.ys: list[str] = []
        floor = 0  # a run never reaches back into the previous match
        for m in at_re.finditer(text):
            at = start = m.start()
            while start > floor and text[start - 1].isspace():
                start -= 1
            floor = m.end()
            if start == at:
                continue  # \s+ needs at least one whitespace character
            self.add(start, at)
            self.ends.append(m.end())
            self.xs.append(m.group(1))
            self.ys.append(m.group(2))
