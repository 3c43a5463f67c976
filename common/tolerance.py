"""How close two results of floating-point arithmetic must be to count as the same (weights, costs, paths).

The same code on another CPU or another BLAS (a different summation order,
fused multiply-adds, other vector widths) or another libm gives results that
differ in their last bits; an iterative fit (the relation weights' proximal
gradient, the modes' inverse optimal control) carries such a difference on
through its iterations (0.573794812852 on one machine, 0.57379481283 on
another: the 11th digit). So results are never compared bit for bit across
machines: numbers are equal when within a stated tolerance, and a
documented comparison (``tbsnav train relations --check``, the tests) says
which.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["WEIGHTS_ABS", "WEIGHTS_REL", "close", "differences"]

WEIGHTS_REL = 1e-6
"""A trained weight is reproduced when within this relative difference of the shipped one.

Machines were seen to differ at about 1e-11; 1e-6 leaves five orders of
margin, and it is far below what changes an answer: the suite checks that
every weight moved by this much gives the same answer on every judged
command and Table I of the paper, while a changed example or feature moves
weights by 1e-3 or more.
"""

WEIGHTS_ABS = 1e-9
"""The absolute difference that is also equal, for weights near zero (the L1 step zeroes some: 0 and
3e-13 are the same weight)."""


def close(a: float, b: float, *, rel: float = WEIGHTS_REL, abs_: float = WEIGHTS_ABS) -> bool:
    """Whether two numbers are the same within the tolerances (NaN is close to NaN, infinities to
    themselves)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def differences(
    expected: Any, got: Any, *, rel: float = WEIGHTS_REL, abs_: float = WEIGHTS_ABS, where: str = ""
) -> list[str]:
    """Where two JSON-like documents differ: numbers beyond the tolerances, anything else at all.

    Each difference is ``where: expected != got`` (``where`` a path such as
    ``relations.left[3]``); an empty list means the same document.
    """
    here = where or "(the document)"
    if isinstance(expected, bool) or isinstance(got, bool):
        return [] if expected == got else [f"{here}: {expected!r} != {got!r}"]
    if isinstance(expected, int | float) and isinstance(got, int | float):
        same = close(float(expected), float(got), rel=rel, abs_=abs_)
        return [] if same else [f"{here}: {expected!r} != {got!r}"]
    if isinstance(expected, Mapping) and isinstance(got, Mapping):
        found = [f"{here}: {key!r} only in one" for key in sorted(set(expected) ^ set(got), key=str)]
        for key in sorted(set(expected) & set(got), key=str):
            inner = f"{where}.{key}" if where else str(key)
            found += differences(expected[key], got[key], rel=rel, abs_=abs_, where=inner)
        return found
    if _is_list(expected) and _is_list(got):
        if len(expected) != len(got):
            return [f"{here}: {len(expected)} items != {len(got)}"]
        found = []
        for k, (a, b) in enumerate(zip(expected, got, strict=True)):
            found += differences(a, b, rel=rel, abs_=abs_, where=f"{where}[{k}]")
        return found
    return [] if expected == got else [f"{here}: {expected!r} != {got!r}"]


def _is_list(value: Any) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str | bytes)
