"""The frozen test set: judged commands on scenes no model change was ever tuned on.

The 72-case set of ``judged_set.py`` was iterated on (its misses led to model
changes), so it is a development set. This set was written, judged and
committed on its own before any model ran on it, and is never edited or tuned
on afterwards: a case the system misses stays a miss.

How every answer here was judged (the rules were written first, then the scenes,
then the answers, by a person standing at the robot):

- The frame is the viewer's: "left of R" is to R's left as the robot looks at R;
  a building's front is its façade facing the robot.
- "G left of R" (right, behind, in front): best is the G in the relation's good
  region (within about 22° of its axis, Logan & Sadler's "good" band) that is
  nearest R (among several on the named side a person means the one next to
  the reference); acceptable is every G within the acceptable band (to about 67°).
- "near R": best is the G with the smallest footprint gap to R; acceptable is a
  G whose gap is not much larger (within about half as much again).
  "away from R": best is the farthest; acceptable the next when nearly as far.
- "G between A and B" (one label twice or two labels, in either order): best is
  the G inside the region joining the two references (on the segment between
  them, within their width); a G beside that region, before or beyond it, is not
  acceptable.
- A constraint said twice means what it means once: the answer is the answer
  without the repetition.
- The mode or a path clause may come after the goal ("drive to the car ...
  quickly", "stay away from the cars and go to the tree"): the answer is that of
  the same command in the usual order.
- "and": the G satisfying both; "or": either; "not": the G outside it.
- A name the robot does not know: the unnamed object meant, and the robot
  should ask first (``confirm``).

A command the system refuses is a miss, not a fault of the set.
``python -m services.grounding.learning.judged_test_set`` writes ``data/judged_test.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from services.grounding.learning.judged_set import BOOK, BUILDING, CAR, CONE, FORMAT, GRASS, disc, rect, scene

OUT = Path(__file__).with_name("data") / "judged_test.json"
"""The frozen test set the evaluation reads beside the development set."""

SCENES: dict[str, dict[str, Any]] = {}
CASES: list[dict[str, Any]] = []

PUMP, TREE, WALL = (
    {"GasPump": 0.9, "TrafficBarrel": 0.1},
    {"Tree": 0.9, "Grass": 0.1},
    {"Wall": 0.9, "Building": 0.1},
)
CUP = {"Cup": 0.9, "Bowl": 0.1}
PHONE = {"Phone": 0.85, "Book": 0.15}
MUG, KEYBOARD, MOUSE = (
    {"Mug": 0.85, "Cup": 0.15},
    {"Keyboard": 0.9, "Book": 0.1},
    {"Mouse": 0.8, "Phone": 0.2},
)

INTO = {"scenes": SCENES, "judged": CASES}

scene(
    "X1-pumps",
    "street",
    (10.0, -5.0),
    60.0,
    "A row of cars across the view with a gas pump in it, and a traffic cone further right with two cars "
    "past it.",
    [
        ("1", disc(20.0, 0.0, 1.0), PUMP, "GasPump"),
        ("2", rect(20.0, 4.0, 4.5, 1.8), CAR, "Car"),
        ("3", rect(20.0, 8.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(20.0, 12.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(20.0, -5.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(20.0, -10.0, 4.5, 1.8), CAR, "Car"),
        ("7", disc(20.0, -20.0, 0.5), CONE, "TrafficCone"),
        ("8", rect(20.0, -26.0, 4.5, 1.8), CAR, "Car"),
        ("9", rect(20.0, -32.0, 4.5, 1.8), CAR, "Car"),
        ("10", disc(35.0, -15.0, 3.0), TREE, "Tree"),
    ],
    [
        (
            "navigate to the car left of the gas pump",
            {"2"},
            {"2", "3", "4"},
            "2, 3 and 4 stand in the row on the pump's left; 2 is the one next to it",
        ),
        (
            "navigate to the car right of the gas pump",
            {"5"},
            {"5", "6", "8", "9"},
            "5, 6, 8, 9 are all on the pump's right in the row; 5 is next to it",
        ),
        (
            "navigate to the car right of the traffic cone",
            {"8"},
            {"8", "9"},
            "8 (6 m) and 9 (12 m) are right of the cone; 8 is next to it",
        ),
        (
            "navigate to the car left of the traffic cone",
            {"6"},
            {"2", "3", "4", "5", "6"},
            "every car from 6 to 2 is left of the cone; 6 is next to it",
        ),
        (
            "navigate to the car near the gas pump",
            {"2"},
            {"2", "5"},
            "2 is 2.6 m from the pump, 5 is 3.6 m, the others much farther",
        ),
        (
            "drive to the car left of the gas pump quickly",
            {"2"},
            {"2", "3", "4"},
            "the mode after the goal: the same as 'quickly to the car left of the gas pump'",
        ),
        (
            "navigate to the car left of the gas pump and left of the gas pump",
            {"2"},
            {"2", "3", "4"},
            "said twice, meant once",
        ),
        (
            "navigate to the car away from the gas pump",
            {"9"},
            {"8", "9"},
            "9 is the farthest from the pump (about 31 m), 8 next (25 m)",
        ),
        (
            "go to the car between the gas pump and the traffic cone",
            {"5", "6"},
            {"5", "6"},
            "5 and 6 both stand in the row between the pump and the cone",
        ),
    ],
    **INTO,
)

scene(
    "X2-gap",
    "street",
    (-20.0, 30.0),
    200.0,
    "A building on the left and a wall on the right with a car in the gap between them, cars before, beyond "
    "and beside, a tree and a lawn.",
    [
        ("1", rect(30.0, 15.0, 10.0, 20.0), BUILDING, "Building"),
        ("2", rect(30.0, -15.0, 10.0, 0.6), WALL, "Wall"),
        ("3", rect(30.0, -5.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(30.0, 32.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(14.0, -6.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(46.0, -5.0, 4.5, 1.8), CAR, "Car"),
        ("7", disc(10.0, 20.0, 3.0), TREE, "Tree"),
        ("8", rect(50.0, 20.0, 12.0, 12.0), GRASS, "Grass"),
        ("9", rect(48.0, -24.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            "navigate to the car between the building and the wall",
            {"3"},
            {"3"},
            "3 stands in the gap between the building and the wall; 5 is before the gap, 6 beyond it",
        ),
        (
            "navigate to the car between the wall and the building",
            {"3"},
            {"3"},
            "the order of the two references does not matter",
        ),
        (
            "navigate to the car left of the building",
            {"4"},
            {"4"},
            "4 stands off the building's left side, level with it",
        ),
        (
            "navigate to the car near the wall",
            {"3"},
            {"3", "5", "6", "9"},
            "3 is beside the wall's middle (8.8 m); 5, 6 and 9 are off its ends (12-13 m)",
        ),
        (
            "go to the car between the building and the wall covertly",
            {"3"},
            {"3"},
            "the mode after the goal",
        ),
        (
            "stay away from the cars and go to the tree",
            {"7"},
            {"7"},
            "the only tree; the path clause comes before the goal",
        ),
        (
            "navigate to the car behind the wall",
            {"9"},
            {"6", "9"},
            "9 is straight beyond the wall from the robot; 6 is beyond it but well off to the left",
        ),
    ],
    **INTO,
)

scene(
    "X3-books",
    "tabletop",
    (0.5, 0.5),
    10.0,
    "Two books side by side with a cup between them, cups left of, beyond and before them, and a phone.",
    [
        ("1", rect(0.60, 0.20, 0.20, 0.14), BOOK, "Book"),
        ("2", rect(0.60, -0.20, 0.20, 0.14), BOOK, "Book"),
        ("3", disc(0.60, 0.00, 0.08), CUP, "Cup"),
        ("4", disc(0.60, 0.42, 0.08), CUP, "Cup"),
        ("5", disc(0.85, 0.00, 0.08), CUP, "Cup"),
        ("6", disc(0.35, -0.20, 0.08), CUP, "Cup"),
        ("7", rect(0.90, -0.35, 0.14, 0.07), PHONE, "Phone"),
    ],
    [
        (
            "navigate to the cup between the two books",
            {"3"},
            {"3"},
            "3 stands between the books; 5 is beyond the pair, 6 before book 2, 4 outside on the left",
        ),
        ("navigate to the cup between the books", {"3"}, {"3"}, "the same without 'two'"),
        (
            "navigate to the cup in front of the book",
            {"6"},
            {"6"},
            "6 stands between the robot and book 2",
        ),
        (
            "navigate to the cup left of the book",
            {"3", "4"},
            {"3", "4"},
            "4 is level on book 1's left, 3 level on book 2's left, both 0.11 m away: either",
        ),
        (
            "navigate to the cup near the phone",
            {"5"},
            {"5"},
            "5 is about 0.3 m from the phone, the others 0.45 m or more",
        ),
        (
            "navigate to the cup between the two books quickly",
            {"3"},
            {"3"},
            "the mode after the goal",
        ),
    ],
    **INTO,
)

REPEATED = "near the building and left of the grass"

scene(
    "X4-repeat",
    "campus",
    (100.0, 100.0),
    135.0,
    "A hall with a lawn on its right; a car and a traffic cone between them, cars far left, before and "
    "beyond the lawn.",
    [
        ("1", rect(80.0, 0.0, 40.0, 30.0), BUILDING, "Building"),
        ("2", rect(80.0, -60.0, 30.0, 30.0), GRASS, "Grass"),
        ("3", rect(80.0, -28.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(80.0, 45.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(40.0, -30.0, 4.5, 1.8), CAR, "Car"),
        ("6", disc(80.0, -20.0, 0.6), CONE, "TrafficCone"),
        ("7", rect(120.0, -90.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            f"navigate to the car {REPEATED}",
            {"3"},
            {"3"},
            "3 is 12 m from the hall and level on the lawn's left; the cone there is not a car",
        ),
        (
            "navigate to the car " + " and ".join([REPEATED] * 10),
            {"3"},
            {"3"},
            "said ten times, meant once",
        ),
        (
            "navigate to the car " + " and ".join([REPEATED] * 30),
            {"3"},
            {"3"},
            "said thirty times, meant once: still a car, still 3",
        ),
        (
            "navigate to the car left of the grass or left of the grass",
            {"3"},
            {"3", "4"},
            "3 and 4 are both on the lawn's left; 3 is next to it",
        ),
        (
            "navigate to the car behind the grass",
            {"7"},
            {"7"},
            "7 is straight beyond the lawn from the robot",
        ),
        (
            "navigate to the car away from the building",
            {"7"},
            {"7"},
            "7 is about 76 m from the hall, the next (4) 29 m",
        ),
    ],
    **INTO,
)

scene(
    "X5-keyboard",
    "tabletop",
    (0.0, 0.0),
    300.0,
    "A keyboard across the view, a mouse close on its right and one farther on its left, mugs beyond, before "
    "and right of it, and an object perception cannot name.",
    [
        ("1", rect(0.50, 0.00, 0.15, 0.45), KEYBOARD, "Keyboard"),
        ("2", rect(0.50, -0.32, 0.10, 0.06), MOUSE, "Mouse"),
        ("3", rect(0.50, 0.50, 0.10, 0.06), MOUSE, "Mouse"),
        ("4", disc(0.75, 0.05, 0.09), MUG, "Mug"),
        ("5", disc(0.30, -0.10, 0.09), MUG, "Mug"),
        ("6", disc(0.50, -0.55, 0.09), MUG, "Mug"),
        ("7", rect(0.80, 0.45, 0.12, 0.12), {}, "Stapler"),
    ],
    [
        ("navigate to the mouse right of the keyboard", {"2"}, {"2"}, "2 is level on the keyboard's right"),
        ("navigate to the mouse left of the keyboard", {"3"}, {"3"}, "3 is level on the keyboard's left"),
        ("navigate to the mug behind the keyboard", {"4"}, {"4"}, "4 is straight beyond the keyboard"),
        (
            "navigate to the mug in front of the keyboard",
            {"5"},
            {"5"},
            "5 is between the robot and the keyboard",
        ),
        (
            "navigate to the mug right of the keyboard",
            {"6"},
            {"6"},
            "6 is level past the keyboard's right end",
        ),
        ("navigate to the mug behind the keyboard covertly", {"4"}, {"4"}, "the mode after the goal"),
        (
            "navigate to the mug not in front of the keyboard and near the keyboard",
            {"4"},
            {"4"},
            "4 (0.13 m) and 6 (0.28 m) are not before it; 4 is the nearer",
        ),
        (
            "navigate to the stapler",
            {"7"},
            {"7"},
            "the robot knows no stapler; 7 is the only object it cannot name, and the person expects to be "
            "asked",
            True,
        ),
    ],
    **INTO,
)

scene(
    "X6-halls",
    "campus",
    (0.0, 0.0),
    45.0,
    "Two halls with a gap between them and a car in it, cars before, beyond and beside, a lawn right of the "
    "right hall with a car between them.",
    [
        ("1", rect(100.0, 40.0, 40.0, 30.0), BUILDING, "Building"),
        ("2", rect(100.0, -40.0, 40.0, 30.0), BUILDING, "Building"),
        ("3", rect(100.0, 0.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(100.0, 70.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(60.0, 0.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(140.0, 5.0, 4.5, 1.8), CAR, "Car"),
        ("7", rect(100.0, -90.0, 30.0, 30.0), GRASS, "Grass"),
        ("8", rect(100.0, -65.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            "navigate to the car between the two buildings",
            {"3"},
            {"3"},
            "3 is in the gap between the halls; 5 is before it, 6 beyond it",
        ),
        ("navigate to the car between the buildings", {"3"}, {"3"}, "the same without 'two'"),
        (
            "navigate to the car between the building and the grass",
            {"8"},
            {"8"},
            "8 is in the gap between the right hall and the lawn; 3 is between the two halls",
        ),
        (
            "navigate to the car left of the building",
            {"4"},
            {"3", "4"},
            "4 is 14 m off the left hall's left side; 3 is 24 m off the right hall's left side",
        ),
        ("go to the car between the two buildings quickly", {"3"}, {"3"}, "the mode after the goal"),
    ],
    **INTO,
)


def document() -> dict[str, Any]:
    """The frozen test set as the evaluation reads it."""
    return {
        "format": FORMAT,
        "description": (
            "The frozen test set: judged by written rules before any model ran on it, committed on its own, "
            "never edited or tuned on afterwards."
        ),
        "scenes": SCENES,
        "cases": CASES,
    }


def main() -> int:
    """Write judged_test.json."""
    OUT.write_text(json.dumps(document(), indent=1) + "\n", encoding="utf-8")
    print(f"wrote {len(CASES)} cases over {len(SCENES)} scenes to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
