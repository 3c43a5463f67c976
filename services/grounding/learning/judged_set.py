"""The hand-judged held-out set, as authored: scenes drawn around the robot and the answers a person gives.

Each scene is written in the robot's own frame (``f`` metres ahead, ``l``
metres to its left), which is how the judgments were reasoned: "the cup a
quarter metre to the left of the book, as I look at the book". The scene is
then placed in the map with the robot at ``origin`` facing ``yaw``, so that
robots face every way while the judgments stay what they were.

For every command the person gives ``best`` (the object(s) they would point
to) and ``acceptable`` (every object they would still accept), with one line
of why, judged before the system was run on any of them. ``confirm`` marks a
goal that rests on a name the robot does not know: the person expects to be
asked before the robot drives. Nothing here is trained on.

``python -m services.grounding.learning.judged_set`` writes ``data/judged.json``
(deterministic); the evaluation reads only that file.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

OUT = Path(__file__).with_name("data") / "judged.json"
"""The set the evaluation reads."""

FORMAT = "tbsnav.judged-set/1"


def rect(f: float, side: float, length: float, width: float, angle_deg: float = 0.0) -> list[list[float]]:
    """A rectangle centred ``f`` ahead and ``side`` left, ``length`` along its axis at ``angle_deg``."""
    a = math.radians(angle_deg)
    ux, uy = math.cos(a), math.sin(a)
    vx, vy = -uy, ux
    corners = []
    for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        corners.append(
            [
                f + sa * length / 2 * ux + sb * width / 2 * vx,
                side + sa * length / 2 * uy + sb * width / 2 * vy,
            ]
        )
    return corners


def disc(f: float, side: float, diameter: float) -> list[list[float]]:
    """An octagon of the given diameter (cups, plates, cones)."""
    r = diameter / 2
    return [[f + r * math.cos(k * math.pi / 4), side + r * math.sin(k * math.pi / 4)] for k in range(8)]


# Objects: (id, polygon in the robot frame, labels, truth).
# Cases: (text, best, acceptable, why[, confirm]).

SCENES: dict[str, dict[str, Any]] = {}
CASES: list[dict[str, Any]] = []


def scene(  # noqa: PLR0917 - one call per scene, read as a table
    name: str,
    scale: str,
    origin: tuple[float, float],
    yaw_deg: float,
    description: str,
    objects,
    cases,
    *,
    scenes: dict[str, dict[str, Any]] | None = None,
    judged: list[dict[str, Any]] | None = None,
):
    """Place a scene authored in the robot frame at ``origin`` facing ``yaw_deg`` and keep its cases.

    Into ``scenes`` and ``judged`` when given (the frozen test set's), else this module's set.
    """
    scenes = SCENES if scenes is None else scenes
    judged = CASES if judged is None else judged
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)

    def place(point: list[float]) -> list[float]:
        f, side = point
        return [round(origin[0] + c * f - s * side, 4), round(origin[1] + s * f + c * side, 4)]

    placed = []
    for object_id, polygon, labels, truth in objects:
        placed.append(
            {"id": object_id, "polygon": [place(p) for p in polygon], "labels": labels, "truth": truth}
        )
    xs = [p[0] for o in placed for p in o["polygon"]] + [origin[0]]
    ys = [p[1] for o in placed for p in o["polygon"]] + [origin[1]]
    margin = 0.2 * max(max(xs) - min(xs), max(ys) - min(ys))
    bounds = [
        round(min(xs) - margin, 3),
        round(min(ys) - margin, 3),
        round(max(xs) + margin, 3),
        round(max(ys) + margin, 3),
    ]
    scenes[name] = {
        "scale": scale,
        "scene": {
            "format": "tbsnav.scene/1",
            "name": name,
            "description": description,
            "robot": {"x": origin[0], "y": origin[1], "yaw": round(yaw, 6)},
            "bounds": bounds,
            "objects": placed,
        },
    }
    for number, case in enumerate(cases, start=1):
        text, best, acceptable, why, *rest = case
        assert set(best) <= set(acceptable), (name, text)
        judged.append(
            {
                "id": f"{name}-{number:02d}",
                "scene": name,
                "text": text,
                "best": sorted(best),
                "acceptable": sorted(acceptable),
                "confirm": bool(rest and rest[0]),
                "why": why,
            }
        )


CUP, BOOK, PHONE = {"Cup": 0.9, "Bowl": 0.1}, {"Book": 0.9, "Laptop": 0.1}, {"Phone": 0.85, "Book": 0.15}
BOWL, PLATE = {"Bowl": 0.85, "Cup": 0.15}, {"Plate": 0.9, "Bowl": 0.1}
MUG, KEYBOARD, MOUSE = (
    {"Mug": 0.85, "Cup": 0.15},
    {"Keyboard": 0.9, "Book": 0.1},
    {"Mouse": 0.8, "Phone": 0.2},
)
CAR, GRASS = {"Car": 0.9, "Building": 0.05, "TrafficCone": 0.05}, {"Grass": 0.95, "Asphalt": 0.05}
BUILDING, CONE = {"Building": 0.92, "Wall": 0.06, "Car": 0.02}, {"TrafficCone": 0.88, "Person": 0.12}

# --- tabletop: objects of 5-45 cm, a viewer half a metre to a metre away ---------------------------

scene(
    "T1-desk",
    "tabletop",
    (0.2, 0.5),
    0.0,
    "A book with a cup on each side of it as the viewer sees it, and a phone behind on the left.",
    [
        ("1", rect(0.60, 0.00, 0.17, 0.24), BOOK, "Book"),
        ("2", disc(0.60, 0.22, 0.08), CUP, "Cup"),
        ("3", disc(0.60, -0.24, 0.08), CUP, "Cup"),
        ("4", disc(0.86, 0.02, 0.08), CUP, "Cup"),
        ("5", disc(0.36, 0.03, 0.08), CUP, "Cup"),
        ("6", rect(0.70, 0.42, 0.15, 0.07, 20.0), PHONE, "Phone"),
    ],
    [
        (
            "navigate to the cup left of the book",
            {"2"},
            {"2"},
            "cup 2 stands level with the book on its left; 4 is beyond it, 5 before it, 3 on its right",
        ),
        (
            "navigate to the cup right of the book",
            {"3"},
            {"3"},
            "cup 3 is level with the book on its right side",
        ),
        (
            "navigate to the cup behind the book",
            {"4"},
            {"4"},
            "cup 4 is straight beyond the book from the viewer",
        ),
        (
            "navigate to the cup in front of the book",
            {"5"},
            {"5"},
            "cup 5 stands between the viewer and the book",
        ),
        (
            "navigate to the cup near the phone",
            {"2"},
            {"2"},
            "cup 2 is about 0.2 m from the phone, the others 0.4 m or more",
        ),
        (
            "navigate to the cup away from the phone",
            {"3"},
            {"3", "5"},
            "cup 3, on the far right, is farthest from the phone; 5 is the next farthest",
        ),
    ],
)

scene(
    "T2-table",
    "tabletop",
    (1.0, 1.0),
    135.0,
    (
        "A plate with bowls around it (one straight beyond it, one beyond and to its left), a bottle "
        "that may be a cup, a cup that may be a bottle."
    ),
    [
        ("1", disc(0.70, 0.00, 0.26), PLATE, "Plate"),
        ("2", disc(0.70, 0.30, 0.15), BOWL, "Bowl"),
        ("3", disc(0.95, 0.22, 0.15), BOWL, "Bowl"),
        ("4", disc(1.00, 0.00, 0.15), BOWL, "Bowl"),
        ("5", disc(0.42, -0.04, 0.15), BOWL, "Bowl"),
        ("6", disc(0.72, -0.30, 0.07), {"Bottle": 0.6, "Cup": 0.4}, "Bottle"),
        ("7", disc(0.40, 0.30, 0.08), {"Cup": 0.85, "Bottle": 0.15}, "Cup"),
    ],
    [
        (
            "navigate to the bowl behind the plate and left of the plate",
            {"3"},
            {"3"},
            (
                "bowl 3 is the only one both beyond the plate and to its left; 4 is straight beyond, 2 level "
                "on the left"
            ),
        ),
        (
            "navigate to the bowl behind the plate",
            {"4"},
            {"3", "4"},
            "bowl 4 is straight beyond the plate; 3 is beyond it too but off to the left",
        ),
        (
            "navigate to the bowl left of the plate",
            {"2"},
            {"2", "3"},
            "bowl 2 is level with the plate on its left; 3 is left but also beyond",
        ),
        (
            "navigate to the bowl behind the plate or in front of the plate",
            {"4", "5"},
            {"3", "4", "5"},
            "4 is beyond the plate and 5 before it; 3 is beyond it on the left",
        ),
        (
            "navigate to the bottle right of the plate",
            {"6"},
            {"6"},
            (
                "6 is probably a bottle and stands right of the plate; 7 is probably a cup, before the plate "
                "on the left"
            ),
        ),
        (
            "navigate to the cup left of the plate",
            {"7"},
            {"7"},
            "7 is the likely cup, before the plate on its left; 6 (maybe a cup) is on the right",
        ),
    ],
)

scene(
    "T3-keyboard",
    "tabletop",
    (0.5, 2.0),
    270.0,
    (
        "A long keyboard across the view, a mug against its middle behind it, a mug off its left end, a mug "
        "far beyond its right end, two mice."
    ),
    [
        ("1", rect(0.60, 0.00, 0.45, 0.15, 90.0), KEYBOARD, "Keyboard"),
        ("2", rect(0.60, -0.30, 0.10, 0.06), MOUSE, "Mouse"),
        ("3", disc(0.74, 0.00, 0.09), MUG, "Mug"),
        ("4", disc(0.60, 0.36, 0.09), MUG, "Mug"),
        ("5", disc(1.00, -0.40, 0.09), MUG, "Mug"),
        ("6", rect(0.95, 0.30, 0.10, 0.06), MOUSE, "Mouse"),
    ],
    [
        (
            "navigate to the mug near the keyboard",
            {"3"},
            {"3", "4"},
            "mug 3 touches the keyboard's middle (2 cm); 4 is 9 cm off its left end; 5 is far",
        ),
        (
            "navigate to the mug behind the keyboard",
            {"3"},
            {"3", "5"},
            "mug 3 is just beyond the keyboard; 5 is beyond it too but past its right end",
        ),
        (
            "navigate to the mug left of the keyboard",
            {"4"},
            {"4"},
            "mug 4 stands past the keyboard's left end, level with it",
        ),
        (
            "navigate to the mouse right of the keyboard",
            {"2"},
            {"2"},
            "mouse 2 sits past the keyboard's right end; mouse 6 is beyond it on the left",
        ),
        (
            "navigate to the mug away from the keyboard",
            {"5"},
            {"5"},
            "mug 5 is about 0.3 m from the keyboard, the others touch it or nearly",
        ),
        (
            "navigate to the mug not near the keyboard",
            {"5"},
            {"5"},
            "only mug 5 is clearly apart from the keyboard",
        ),
    ],
)

# A book off to the viewer's left (35 degrees): its sides are as seen looking at it,
# not along the viewer's heading.
_U = (0.70 / math.hypot(0.70, 0.50), 0.50 / math.hypot(0.70, 0.50))
_LEFT = (-_U[1], _U[0])


def _around(f: float, side: float, along: float, left: float) -> tuple[float, float]:
    return (f + along * _U[0] + left * _LEFT[0], side + along * _U[1] + left * _LEFT[1])


scene(
    "T4-offaxis",
    "tabletop",
    (3.0, -1.0),
    60.0,
    (
        "A book off to the viewer's left, cups on each of its sides as seen looking at it, one beyond it and "
        "to its right."
    ),
    [
        ("1", rect(0.70, 0.50, 0.17, 0.24, math.degrees(math.atan2(0.5, 0.7))), BOOK, "Book"),
        ("2", disc(*_around(0.70, 0.50, 0.0, 0.25), 0.08), CUP, "Cup"),
        ("3", disc(*_around(0.70, 0.50, 0.25, 0.0), 0.08), CUP, "Cup"),
        ("4", disc(*_around(0.70, 0.50, -0.25, 0.0), 0.08), CUP, "Cup"),
        ("5", disc(*_around(0.70, 0.50, 0.0, -0.25), 0.08), CUP, "Cup"),
        ("6", disc(*_around(0.70, 0.50, 0.2, -0.2), 0.08), CUP, "Cup"),
    ],
    [
        (
            "navigate to the cup left of the book",
            {"2"},
            {"2"},
            "looking at the book, cup 2 is level with it on the left",
        ),
        (
            "navigate to the cup right of the book",
            {"5"},
            {"5", "6"},
            "cup 5 is level with the book on its right; 6 is right but also beyond",
        ),
        (
            "navigate to the cup behind the book",
            {"3"},
            {"3", "6"},
            "cup 3 is straight beyond the book along the line of sight; 6 is beyond it on the right",
        ),
        (
            "navigate to the cup in front of the book",
            {"4"},
            {"4"},
            "cup 4 is between the viewer and the book",
        ),
        (
            "navigate to the cup behind the book and right of the book",
            {"6"},
            {"6"},
            "only cup 6 is both beyond the book and to its right",
        ),
        (
            "navigate to the cup in front of the book or left of the book",
            {"2", "4"},
            {"2", "4"},
            "4 is before the book and 2 on its left; either fits the 'or'",
        ),
    ],
)

# --- street: cars, cones, grass patches and buildings of 1-50 m --------------------------------------

scene(
    "S1-parking",
    "street",
    (40.0, 30.0),
    200.0,
    (
        "A grass patch with a car on each side, one beyond it and to its left, and a building beyond on the "
        "left."
    ),
    [
        ("1", rect(14.0, 0.0, 6.0, 6.0), GRASS, "Grass"),
        ("2", rect(14.0, 6.0, 4.5, 1.8), CAR, "Car"),
        ("3", rect(21.0, 0.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(19.5, 5.5, 4.5, 1.8), CAR, "Car"),
        ("5", rect(7.0, -1.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(14.0, -7.0, 4.5, 1.8), CAR, "Car"),
        ("7", rect(30.0, 12.0, 20.0, 10.0), BUILDING, "Building"),
    ],
    [
        (
            "navigate to the car behind the grass and left of the grass",
            {"4"},
            {"4"},
            (
                "car 4 is the only one both beyond the grass and to its left; 3 is straight beyond, 2 level "
                "on the left"
            ),
        ),
        (
            "navigate to the car behind the grass",
            {"3"},
            {"3", "4"},
            "car 3 is straight beyond the grass; 4 is beyond it but off to the left",
        ),
        (
            "navigate to the car left of the grass",
            {"2"},
            {"2", "4"},
            "car 2 is level with the grass on its left; 4 is left and beyond",
        ),
        (
            "navigate to the car right of the grass",
            {"6"},
            {"6"},
            "car 6 is level with the grass on its right",
        ),
        (
            "navigate to the car in front of the grass",
            {"5"},
            {"5"},
            "car 5 is between the robot and the grass",
        ),
        (
            "navigate to the car near the building",
            {"4"},
            {"2", "4"},
            (
                "car 4 stands under a metre from the building's corner; 2 is about 4 m from it, the others "
                "farther"
            ),
        ),
    ],
)

scene(
    "S2-longbuilding",
    "street",
    (0.0, 0.0),
    90.0,
    (
        "A 50 m long building broadside to the robot: a car against the middle of its front, a car off its "
        "left corner, one beyond it, one past its right end, one far in front, two cones before it."
    ),
    [
        ("1", rect(25.0, 0.0, 10.0, 50.0), BUILDING, "Building"),
        ("2", rect(17.5, 3.0, 4.5, 1.8, 90.0), CAR, "Car"),
        ("3", rect(14.5, 29.0, 4.5, 1.8, 90.0), CAR, "Car"),
        ("4", rect(6.0, -8.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(36.0, -5.0, 4.5, 1.8, 90.0), CAR, "Car"),
        ("6", rect(24.0, -31.0, 4.5, 1.8, 90.0), CAR, "Car"),
        ("7", disc(12.0, 10.0, 0.4), CONE, "TrafficCone"),
        ("8", disc(12.0, -12.0, 0.4), CONE, "TrafficCone"),
    ],
    [
        (
            "navigate to the car near the building",
            {"2"},
            {"2", "3", "5", "6"},
            (
                "car 2 is parked 1.6 m from the front façade; 6, 3 and 5 are 4-5 m from it (past the right "
                "end, off the left corner, beyond it); 4 is 12 m out"
            ),
        ),
        (
            "navigate to the car behind the building",
            {"5"},
            {"5"},
            "only car 5 is on the far side of the building, however far the drive round",
        ),
        (
            "navigate to the car right of the building",
            {"6"},
            {"6"},
            "car 6 stands past the building's right end",
        ),
        (
            "navigate to the car in front of the building",
            {"2"},
            {"2", "4"},
            "car 2 is right in front of the façade; 4 is in front too but 12 m out and to the right",
        ),
        (
            "navigate to the cone left of the building",
            {"7"},
            {"7"},
            "neither cone is past the building's end; 7 stands before its left half, 8 before its right half",
        ),
        (
            "navigate to the car away from the building",
            {"4"},
            {"4"},
            (
                "car 4, far out in front, is about 12 m from the building; every other car is about 5 m from "
                "it or less"
            ),
        ),
    ],
)

_U30 = (math.cos(math.radians(30.0)), math.sin(math.radians(30.0)))

scene(
    "S3-rotated",
    "street",
    (-20.0, 15.0),
    -45.0,
    (
        "A building turned 30 degrees to the line of sight, cars on its four sides (one only perhaps a car), "
        "people and cones that perception confuses, and an object perception cannot name."
    ),
    [
        ("1", rect(20.0, 0.0, 16.0, 10.0, 30.0), BUILDING, "Building"),
        ("2", rect(34.0, 4.0, 4.5, 1.8, 30.0), CAR, "Car"),
        ("3", rect(18.0, 14.0, 4.5, 1.8, 30.0), CAR, "Car"),
        ("4", rect(22.0, -13.0, 4.5, 1.8, 30.0), CAR, "Car"),
        ("5", rect(7.0, -2.0, 4.5, 1.8, 0.0), CAR, "Car"),
        ("6", rect(30.0, -12.0, 4.5, 1.8, 30.0), {"Car": 0.5, "Building": 0.3, "Wall": 0.2}, "Car"),
        ("7", rect(10.0, 8.0, 1.8, 0.6, 0.0), {}, "Bench"),
        ("8", disc(12.0, -6.0, 0.5), {"Person": 0.7, "TrafficCone": 0.3}, "Person"),
        ("9", disc(12.0, 6.0, 0.4), {"TrafficCone": 0.6, "Person": 0.4}, "TrafficCone"),
    ],
    [
        (
            "navigate to the car behind the building",
            {"2"},
            {"2"},
            "car 2 is beyond the building's far end, hidden behind it from the robot",
        ),
        (
            "navigate to the car left of the building",
            {"3"},
            {"3"},
            "car 3 stands off the building's left side",
        ),
        (
            "navigate to the car right of the building",
            {"4"},
            {"4", "6"},
            "car 4 is off its right side; 6, only perhaps a car, is right and farther back",
        ),
        (
            "navigate to the car in front of the building",
            {"5"},
            {"5"},
            "car 5 is between the robot and the building",
        ),
        (
            "navigate to the bench",
            {"7"},
            {"7"},
            (
                "the robot knows no bench; 7 is the only object it cannot name, so the person means it, and "
                "expects to be asked"
            ),
            True,
        ),
        (
            "navigate to the person right of the traffic cone",
            {"8"},
            {"8"},
            "8, probably a person, is 12 m right of cone 9; no other object may be a person",
        ),
    ],
)

scene(
    "S4-intersection",
    "street",
    (60.0, -20.0),
    180.0,
    (
        "A grass patch with a building on its left; cars left of the grass (by the building), beyond it, "
        "beyond-left by the building, right of it far from the building, and before it."
    ),
    [
        ("1", rect(15.0, 0.0, 8.0, 8.0), GRASS, "Grass"),
        ("2", rect(15.0, 16.0, 12.0, 8.0), BUILDING, "Building"),
        ("3", rect(15.0, 7.5, 4.5, 1.8), CAR, "Car"),
        ("4", rect(24.0, 0.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(15.0, -9.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(5.0, 1.0, 4.5, 1.8), CAR, "Car"),
        ("7", rect(26.0, 14.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            "navigate to the car not near the building",
            {"5"},
            {"4", "5", "6"},
            "car 5 is about 20 m from the building, 4 and 6 about 10 m; 3 and 7 are within 4 m of it",
        ),
        (
            "navigate to the car behind the grass or left of the grass",
            {"3", "4"},
            {"3", "4", "7"},
            "4 is beyond the grass and 3 on its left; 7 is beyond it on the left",
        ),
        (
            "navigate to the car left of the grass and near the building",
            {"3"},
            {"3", "7"},
            (
                "car 3 is level with the grass on its left and 3.6 m from the building; 7 is by the building "
                "but beyond the grass"
            ),
        ),
        (
            "navigate to the car behind the grass and not near the building",
            {"4"},
            {"4"},
            (
                "car 4 is straight beyond the grass and 11 m from the building; 7 is beyond too but next to "
                "the building"
            ),
        ),
        (
            "navigate to the car away from the building",
            {"5"},
            {"5"},
            "car 5, right of the grass, is the farthest from the building by 10 m",
        ),
        (
            "navigate to the car in front of the grass",
            {"6"},
            {"6"},
            "car 6 stands between the robot and the grass",
        ),
    ],
)

# --- campus: buildings of 20-120 m, fields, car parks -------------------------------------------------

scene(
    "C1-quad",
    "campus",
    (-100.0, 50.0),
    30.0,
    (
        "A 60 m x 40 m lawn with a building on each of its sides, cars between the lawn and the left "
        "building, by the building beyond, and before the lawn on the right."
    ),
    [
        ("1", rect(120.0, 0.0, 60.0, 40.0), GRASS, "Grass"),
        ("2", rect(120.0, 55.0, 80.0, 25.0), BUILDING, "Building"),
        ("3", rect(200.0, 0.0, 30.0, 30.0), BUILDING, "Building"),
        ("4", rect(120.0, -55.0, 40.0, 20.0), BUILDING, "Building"),
        ("5", rect(50.0, 5.0, 25.0, 25.0), BUILDING, "Building"),
        ("6", rect(120.0, 30.0, 4.5, 1.8), CAR, "Car"),
        ("7", rect(205.0, 25.0, 4.5, 1.8), CAR, "Car"),
        ("8", rect(60.0, -30.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            "navigate to the building left of the grass",
            {"2"},
            {"2"},
            "building 2 runs along the lawn's left side",
        ),
        ("navigate to the building behind the grass", {"3"}, {"3"}, "building 3 stands beyond the lawn"),
        (
            "navigate to the building right of the grass",
            {"4"},
            {"4"},
            "building 4 is along the lawn's right side",
        ),
        (
            "navigate to the building in front of the grass",
            {"5"},
            {"5"},
            "building 5 stands between the robot and the lawn",
        ),
        (
            "navigate to the car left of the grass",
            {"6"},
            {"6"},
            "car 6 is level with the lawn on its left; 7 is far beyond, 8 before it on the right",
        ),
        ("navigate to the car behind the grass", {"7"}, {"7"}, "car 7 is beyond the lawn, by building 3"),
    ],
)

scene(
    "C2-longhall",
    "campus",
    (30.0, 200.0),
    135.0,
    (
        "A 120 m hall seen end-on: a car beside its middle on the left, one past its far end, one by its "
        "near end on the right, one on its right side by a lawn."
    ),
    [
        ("1", rect(80.0, 0.0, 120.0, 20.0), BUILDING, "Building"),
        ("2", rect(80.0, 13.0, 4.5, 1.8), CAR, "Car"),
        ("3", rect(150.0, 8.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(10.0, -14.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(80.0, -45.0, 30.0, 30.0), GRASS, "Grass"),
        ("6", rect(90.0, -22.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            "navigate to the car near the building",
            {"2"},
            {"2"},
            "car 2 is parked 2 m from the hall's side; the others are about 8 m or more from it",
        ),
        ("navigate to the car behind the building", {"3"}, {"3"}, "car 3 is past the hall's far end"),
        ("navigate to the car left of the building", {"2"}, {"2"}, "car 2 stands along the hall's left side"),
        (
            "navigate to the car in front of the building",
            {"4"},
            {"4"},
            "car 4 is by the hall's near end, between it and the robot",
        ),
        ("navigate to the car right of the building", {"6"}, {"6"}, "car 6 is along the hall's right side"),
        (
            "navigate to the car near the grass",
            {"6"},
            {"6"},
            "car 6 is about 7 m from the lawn; every other car is 40 m or more from it",
        ),
    ],
)

scene(
    "C3-uncertain",
    "campus",
    (200.0, -40.0),
    250.0,
    (
        "A building with an unnamed object on its left, an object beyond it that is only perhaps a car, a "
        "car on its right and one before it, another building far off."
    ),
    [
        ("1", rect(100.0, 0.0, 30.0, 40.0), BUILDING, "Building"),
        ("2", rect(100.0, 40.0, 6.0, 6.0), {}, "Tree"),
        ("3", rect(140.0, 5.0, 5.0, 2.0), {"Car": 0.55, "Building": 0.45}, "Car"),
        ("4", rect(100.0, -42.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(72.0, 2.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(30.0, -60.0, 20.0, 20.0), BUILDING, "Building"),
    ],
    [
        (
            "navigate to the car behind the building",
            {"3"},
            {"3"},
            "3 is the only object beyond the building; it is perhaps a car, and no other car fits",
        ),
        ("navigate to the car right of the building", {"4"}, {"4"}, "car 4 is off the building's right side"),
        (
            "navigate to the car in front of the building",
            {"5"},
            {"5"},
            "car 5 stands before the building's front",
        ),
        (
            "navigate to the tree left of the building",
            {"2"},
            {"2"},
            (
                "the robot knows no tree; 2, the unnamed object on the building's left, is the one meant, "
                "and the person expects to be asked"
            ),
            True,
        ),
        (
            "navigate to the tree",
            {"2"},
            {"2"},
            "the robot knows no tree; 2 is the only object it cannot name",
            True,
        ),
        (
            "navigate to the car near the building",
            {"5"},
            {"5"},
            "car 5 is about 11 m from the building's front; 4 and 3 are about 20 m from it",
        ),
    ],
)

scene(
    "C4-yard",
    "campus",
    (-50.0, 20.0),
    315.0,
    (
        "A 50 m building broadside to the robot: cars beyond it, beyond-left, left of it, before it and "
        "right of it; a lawn far on the left."
    ),
    [
        ("1", rect(100.0, 0.0, 20.0, 50.0), BUILDING, "Building"),
        ("2", rect(100.0, 80.0, 30.0, 30.0), GRASS, "Grass"),
        ("3", rect(130.0, 0.0, 4.5, 1.8), CAR, "Car"),
        ("4", rect(130.0, 45.0, 4.5, 1.8), CAR, "Car"),
        ("5", rect(100.0, 45.0, 4.5, 1.8), CAR, "Car"),
        ("6", rect(70.0, -10.0, 4.5, 1.8), CAR, "Car"),
        ("7", rect(100.0, -50.0, 4.5, 1.8), CAR, "Car"),
    ],
    [
        (
            "navigate to the car behind the building and left of the building",
            {"4"},
            {"4"},
            "car 4 is the only one both beyond the building and past its left end",
        ),
        (
            "navigate to the car behind the building",
            {"3"},
            {"3", "4"},
            "car 3 is straight beyond the building; 4 is beyond it past its left end",
        ),
        (
            "navigate to the car left of the building",
            {"5"},
            {"4", "5"},
            "car 5 is past the building's left end, level with it; 4 is left and beyond",
        ),
        (
            "navigate to the car in front of the building",
            {"6"},
            {"6"},
            "car 6 is between the robot and the building",
        ),
        ("navigate to the car right of the building", {"7"}, {"7"}, "car 7 is past the building's right end"),
        (
            "navigate to the car behind the building or right of the building",
            {"3", "7"},
            {"3", "4", "7"},
            "3 is beyond the building and 7 right of it; 4 is beyond it on the left",
        ),
    ],
)


def document() -> dict[str, Any]:
    """The set as the evaluation reads it."""
    return {
        "format": FORMAT,
        "description": (
            "Hand-judged held-out commands: best and acceptable answers, judged as a person standing at the "
            "robot before any run of the system; never trained on, never edited after a run."
        ),
        "scenes": SCENES,
        "cases": CASES,
    }


def main() -> int:
    """Write judged.json."""
    OUT.write_text(json.dumps(document(), indent=1) + "\n", encoding="utf-8")
    print(f"wrote {len(CASES)} cases over {len(SCENES)} scenes to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
