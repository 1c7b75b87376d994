"""The one rule by which every row of FINDINGS.md gets its verdict, applied by code.

A report's claim is split into its parts. Each part is one measured effect with its standard
error, signed so that positive is the claimed direction, and the size the claim needs:

- an **effect** part ("A is better than B") *holds* when the effect exceeds both its size and
  two standard errors; it is *reversed* when it exceeds them the other way; else it is *absent*;
- a **closeness** part ("little difference between A and B") *holds* when the effect's two
  standard errors on either side lie within ±size; it is *absent* otherwise.

A claim is **reproduced** when every part holds, **not reproduced** when none does, and
**partly reproduced** otherwise, naming the parts that hold and those that do not. A part
without a number (a claim the report does not quantify) is listed as not judged and does not
count.
"""

from __future__ import annotations

import math

RULE = ("**The verdict rule** (`benchmarks/_verdict.py`, applied by `findings.py` to every row that lists its parts): "
        "a claim is split into parts, each a measured effect ± standard error signed so that positive is the claimed "
        "direction. An effect part holds when it exceeds both the size the claim needs and 2 s.e., is reversed past "
        "both the other way, and is absent otherwise; a closeness part ('little difference') holds when its ±2 s.e. "
        "interval lies within ±size. Reproduced: every part holds; not reproduced: none does; partly: some do, each "
        "named. Parts the report does not quantify are listed as not judged and do not count.")


def part(name: str, effect: float, se: float, size: float, kind: str = "effect") -> dict:
    """One part of a claim: effect and se in the claim's unit (%, points), positive = as claimed;
    size: what the claim needs; kind 'effect' or 'closeness'."""
    if kind not in ("effect", "closeness"):
        raise ValueError(f"kind must be 'effect' or 'closeness', got {kind!r}")
    return {"part": name, "effect": float(effect), "se": float(se), "size": float(size), "kind": kind}


def not_judged(name: str) -> dict:
    """A part the report states without a number to test."""
    return {"part": name, "kind": "not judged"}


def state(p: dict) -> str:
    """'holds', 'absent', 'reversed', or 'not judged' (no number, or not finite)."""
    if p["kind"] == "not judged" or not (math.isfinite(p["effect"]) and math.isfinite(p["se"])):
        return "not judged"
    if p["kind"] == "closeness":
        return "holds" if abs(p["effect"]) + 2 * p["se"] < p["size"] else "absent"
    bar = max(p["size"], 2 * p["se"])
    return "holds" if p["effect"] > bar else "reversed" if p["effect"] < -bar else "absent"


def verdict(parts: list[dict]) -> str:
    """The claim's verdict from its parts, by the rule above."""
    states = [(p["part"], state(p)) for p in parts]
    judged = [(n, s) for n, s in states if s != "not judged"]
    if not judged:
        return "not settled (no part has a number)"
    held = [n for n, s in judged if s == "holds"]
    if len(held) == len(judged):
        return "reproduced"
    if not held:
        return "not reproduced"
    missed = [f"{n} ({s})" for n, s in judged if s != "holds"]
    return f"partly reproduced: holds: {'; '.join(held)}. Does not: {'; '.join(missed)}"


def describe(p: dict) -> str:
    """One part as the table prints it: name, effect ± se against its size, and its state."""
    if p["kind"] == "not judged":
        return f"{p['part']}: not judged"
    need = f"within ±{p['size']:g}" if p["kind"] == "closeness" else f"needs > {p['size']:g}"
    return f"{p['part']}: {p['effect']:+.2f} ± {p['se']:.2f} ({need}): {state(p)}"
