"""Small text helpers shared by the summary and the report: numbers, ranges, tables."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = ["num", "fmt", "onoff", "span", "band", "md_table"]


def num(x) -> float:
    """x as a float; NaN for None or anything that is not a number."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def fmt(x, digits: int, suffix: str = "") -> str:
    """x with `digits` decimals and a suffix, "n/a" when not a finite number."""
    x = num(x)
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}{suffix}"


def onoff(coulomb) -> str:
    return "on" if coulomb else "off"


def span(values, digits: int, unit: str = "") -> str:
    """'a to b' (or 'a' when they agree to the digits shown), with a unit."""
    a, b = fmt(min(values), digits), fmt(max(values), digits)
    return f"{a}{unit}" if a == b else f"{a} to {b}{unit}"


def band(b, digits: int) -> str:
    """'[lo, hi]' of a band, '' when it is unknown (None)."""
    return "" if b is None else f"[{fmt(b[0], digits)}, {fmt(b[1], digits)}]"


def md_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """A Markdown table's lines."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


SUPPLY_WORDS = {
    "supply": "the energy the supply delivers per metre, with regeneration (the criterion "
              "with the Joule losses on the motor torque plus the impact loss per metre)",
    "supply_no_regen": "the energy the supply delivers per metre without regeneration "
                       "(int sum_j max(P_j, 0) dt / L)",
}  # fmt: skip


def supply_section(conv, weak, rows) -> list[str]:
    """The electrical section when the stage minimised a supply energy (`search.electrical
    = "supply"` or `"supply_no_regen"`, docs/friction.md)."""
    name = conv["name"]
    return [
        f"## Table I, electrical criterion: {name}", "",
        f"{conv['n_converged']} of {conv['n']} {name}* optima converged (certified, and at "
        f"least 3 exact solves from distinct starts within 1 %), {conv['n_certified']} "
        "certified" + (f"; not converged: {', '.join(weak)}." if weak else "."), "",
        f"{name}: {SUPPLY_WORDS[name]} (`search.electrical = \"{name}\"`; docs/friction.md). "
        f"{name}* is solved for on its own (exact solves from the C optimum and the search's "
        f"next best gaits); beside it, C* and {name} of the C optimum, then C and the impact "
        f"loss of the {name}* gait.", "",
        *md_table(["series", "set", "v [m/s]", "C* [J/m]", f"{name} of the C optimum [J/m]",
                   f"{name}* [J/m]", "its gait's C [J/m]", "its impact loss [J/m]",
                   f"impact / {name}*"], rows),
    ]  # fmt: skip
