"""The severity words of one obstruction (spec §1) and the ratios that separate them.

One home for the words that the trace writer puts into degree-style
sentences, the strict parser accepts, and an obstruction edge reports as
its ``degree``. It imports nothing, so the graph code and the text code
both take it from below.
"""

from __future__ import annotations

DEGREES = ("slightly", "partially", "mostly", "heavily")  # least hidden first
BOUNDS = (0.10, 0.40, 0.70)  # a ratio below BOUNDS[k] is DEGREES[k]; from the last bound on, the last word


def degree_word(ratio: float) -> str:
    """Severity word of a ratio: slightly < 0.10 <= partially < 0.40 <= mostly < 0.70 <= heavily."""
    for word, bound in zip(DEGREES, BOUNDS):
        if ratio < bound:
            return word
    return DEGREES[-1]
