"""Numbers as text that reads the way the number is judged: never at or across its threshold."""

from __future__ import annotations

from collections.abc import Iterable


def judged(value: float, levels: Iterable[float], digits: int = 2) -> str:
    """``value`` in fixed point with ``digits`` decimals, or more where rounding would put it at or
    across one of ``levels`` it is judged against (a power of 0.7954 beside a threshold of 0.8 is
    ``0.795``, not ``0.80``; a Q² of 0.4996 beside 0.5 is ``0.4996``); a small number keeps its sign
    and size (-0.001 is ``-0.001``, never ``-0.00``), and a zero prints without a sign."""
    levels = tuple(levels)
    value = float(value) + 0.0  # + 0.0: a negative zero prints as 0
    for places in range(digits, digits + 8):
        text = f"{value:.{places}f}"
        shown = float(text)
        if value != 0 and shown == 0:
            continue
        if all((value < level) == (shown < level) for level in levels):
            return text
    return text
