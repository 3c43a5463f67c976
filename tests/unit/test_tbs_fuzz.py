"""Fuzzing the TBS parser: 10,000 random and mutated strings raise nothing but TbsError, each quickly."""

from __future__ import annotations

import random
import time

import pytest

from common.tbs import TbsError, parse
from common.tbs.synonyms import PHRASES

pytestmark = pytest.mark.unit

SEEDS = [
    "Navigate around the building to the car left of the fire hydrant and near the tree",
    "Navigate to Car behind of Grass or left of Grass and near of Building",
    "Navigate covertly to a fire hydrant behind the building",
    "search for the car that is near the building",
    "observe the building from behind the car",
    "navigate quickly, around the building near the car, to the tree.",
    'navigate to "Left" not (near tree or (right of wall and not away from house))',
]
KEYWORDS = [*sorted({" ".join(words) for words in PHRASES}), "(", ")", ".", ",", '"', "of", "is"]
CHARACTERS = "abcdefghijklmnopqrstuvwxyzABC XYZ  ()().,\"'’-_\\\t\né漢🙂"
CONTROLS = "\x00\x07\x1b\x7f"

# CPU time, not wall time: the bound is about the parser's own work, not about other
# processes on a shared machine.
BOUND_SECONDS = 0.050


def random_text(rng: random.Random) -> str:
    """Characters, keywords and words in any order, up to a little over the length limit."""
    if rng.random() < 0.5:
        text = "".join(rng.choice(CHARACTERS) for _ in range(rng.randint(0, 80)))
    else:
        words = [
            rng.choice(KEYWORDS) if rng.random() < 0.6 else rng.choice(["car", "tree", "x"])
            for _ in range(40)
        ]
        text = " ".join(words[: rng.randint(1, 40)]) * rng.choice([1, 1, 1, 30])
    if rng.random() < 0.05:
        at = rng.randint(0, len(text))
        text = text[:at] + rng.choice(CONTROLS) + text[at:]
    return text


def mutate(rng: random.Random, text: str) -> str:
    """Delete, swap or insert characters or keywords in a valid command, a few times over."""
    for _ in range(rng.randint(1, 4)):
        choice = rng.random()
        at = rng.randint(0, len(text))
        if choice < 0.25 and text:
            end = min(len(text), at + rng.randint(1, 6))
            text = text[:at] + text[end:]
        elif choice < 0.5 and len(text) > 1:
            i, j = sorted(rng.sample(range(len(text)), 2))
            text = text[:i] + text[j] + text[i + 1 : j] + text[i] + text[j + 1 :]
        elif choice < 0.75:
            text = text[:at] + rng.choice(CHARACTERS) + text[at:]
        else:
            text = text[:at] + f" {rng.choice(KEYWORDS)} " + text[at:]
    return text


def test_ten_thousand_random_and_mutated_strings_raise_only_tbs_errors_in_bounded_time() -> None:
    rng = random.Random(20160516)
    texts = [random_text(rng) for _ in range(5000)] + [mutate(rng, rng.choice(SEEDS)) for _ in range(5000)]
    outcomes = {"parsed": 0, "refused": 0}
    parse(SEEDS[0])  # the parser is built once per process, on first use; that is not a parse's cost
    slowest = 0.0
    for text in texts:
        start = time.process_time()
        try:
            parse(text)
            outcomes["parsed"] += 1
        except TbsError:
            outcomes["refused"] += 1
        slowest = max(slowest, time.process_time() - start)
    assert sum(outcomes.values()) == 10_000
    # Both outcomes occur, so the fuzzing reaches the parser's successful paths as well as its errors.
    assert outcomes["parsed"] > 100
    assert outcomes["refused"] > 5000
    assert slowest < BOUND_SECONDS, f"slowest parse took {slowest * 1e3:.1f} ms"
