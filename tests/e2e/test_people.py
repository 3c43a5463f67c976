"""The console's teach and study pages in Chromium, against the shared live system: a person's clicks
become a profile that retrains from the page, and three scripted participants run a Table II study."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright
from support import bus_flags, run_tbsnav
from views_clients import REPLY_MS, gateway_chip, send_on_page

from bench.views import CHROMIUM, CHROMIUM_FLAGS, start_view
from common.scene import Pose, Scene, SceneObject, default_scene, save_scene
from services.grounding.relations import shipped_weights_path

pytestmark = pytest.mark.e2e

PAGE_MS = 20_000
"""Deadline (ms) for the page to show an answer kept or a question asked."""

TRAIN_MS = 240_000
"""Deadline (ms) for a retraining started from the page to finish (a child process, on a loaded machine)."""

FRONT = "navigate to the car in front of the building"


def _rect(name: str, corners: tuple[float, float, float, float], label: str) -> SceneObject:
    x0, y0, x1, y1 = corners
    return SceneObject(name, ((x0, y0), (x1, y0), (x1, y1), (x0, y1)), {label: 0.95, "Wall": 0.05})


def house_scenes(folder: Path) -> list[Path]:
    """Three scenes of a building ahead of the robot, a car on the robot's side and one beyond it."""
    paths = []
    for number, (shift, depth) in enumerate(((0.0, 10.0), (4.0, 12.0), (-3.0, 9.0))):
        objects = (
            _rect("house", (6 + shift, depth, 14 + shift, depth + 4), "Building"),
            _rect("near-car", (9 + shift, depth - 4, 11 + shift, depth - 3), "Car"),
            _rect("far-car", (9 + shift, depth + 7, 11 + shift, depth + 8), "Car"),
        )
        scene = Scene(robot=Pose(10 + shift, 0, 1.5708), objects=objects, bounds=(-10, -5, 30, 30))
        path = folder / f"house{number}.json"
        save_scene(scene, path)
        paths.append(path)
    return paths


STUDY_COMMANDS = (
    "Navigate to Car behind of Grass",
    "Navigate to Car left of Grass",
    "Navigate to Car behind of Grass and left of Grass",
    "Navigate to Car not near of Building",
)
"""Two simple and two complex commands of the paper's Table I."""


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, system) -> Iterator[dict]:
    """A study file, teach scenes, a profiles folder, and `tbsnav console` serving them (a client of the
    shared system)."""
    folder = tmp_path_factory.mktemp("people")
    scenes = house_scenes(folder)
    study = folder / "studies" / "lab.json"
    command = ["study", "new", str(study), "--participant", "p1,p2,p3"]
    for text in STUDY_COMMANDS:
        command += ["--command", text]
    done = run_tbsnav(command, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    flags = ["--port", "0", "--profiles", str(folder / "profiles"), "--study", str(study)]
    for scene in scenes:
        flags += ["--teach-scene", str(scene)]
    console = start_view("console", [*flags, *bus_flags(system.endpoint, system.robot)])
    yield {"url": console.url.rstrip("/"), "folder": folder, "study": study, "scenes": scenes}
    code, printed = console.stop()
    assert code == 0 and "Traceback" not in printed, printed


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    """One Chromium; each participant gets a context of their own (their own device)."""
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(
            executable_path=shutil.which("chromium") or CHROMIUM, headless=True, args=list(CHROMIUM_FLAGS)
        )
        yield launched
        launched.close()


def device(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1300, "height": 800})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    yield page
    context.close()
    assert errors == []


@pytest.fixture
def page(browser) -> Iterator[Page]:
    yield from device(browser)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _click_blank(page: Page) -> None:
    """Click the map's top-left corner, where no object is."""
    box = page.locator("#map").bounding_box()
    page.mouse.click(box["x"] + 3, box["y"] + 3)


def test_the_live_map_draws_every_object_as_a_clickable_element_with_its_id(page, system, tmp_path):
    profiles = tmp_path / "profiles"
    console = start_view(
        "console", ["--port", "0", "--profiles", str(profiles), *bus_flags(system.endpoint, system.robot)]
    )
    try:
        page.goto(console.url)
        expect(gateway_chip(page)).to_have_class(re.compile(r"\balive\b"), timeout=REPLY_MS)
        ids = [obj.id for obj in default_scene().objects]
        expect(page.locator("#objects [data-object-id]")).to_have_count(len(ids), timeout=PAGE_MS)
        for object_id in ids:
            expect(page.locator(f"[data-object-id='{object_id}']")).to_have_count(1)
        page.locator("[data-object-id='12']").click()
        expect(page.locator("#map-info")).to_contain_text("object 12: unknown")
        # While the gateway asks which car, a click on one of its candidates answers with that car's id.
        reply = send_on_page(page, "navigate to the car")
        expect(reply).to_have_class(re.compile(r"\bclarify\b"), timeout=REPLY_MS)
        chosen = reply.locator(".candidate").nth(1).get_attribute("data-id")
        page.locator(f"[data-object-id='{chosen}']").click()
        answer = page.locator("#history .entry").last
        expect(answer.locator(".said")).to_have_text(chosen)
        expect(answer.locator(".reply")).to_have_class(re.compile(r"\bok\b"), timeout=REPLY_MS)
        expect(answer.locator(".message")).to_contain_text(f"object {chosen}")
        # Without a scene file, the teach page asks about the robot's live world, drawn the same way.
        page.goto(console.url.rstrip("/") + "/teach?profile=bob")
        expect(page.locator("#prompt")).to_have_text(re.compile(r"^Click the "), timeout=PAGE_MS)
        expect(page.locator("#objects [data-object-id]")).to_have_count(len(ids))
        page.locator("[data-object-id='14']").click()
        expect(page.locator("#answered")).to_have_text("1", timeout=PAGE_MS)
        (line,) = _lines(profiles / "bob" / "examples.jsonl")
        assert line["answer"] == "14" and len(line["scene"]["objects"]) == len(ids)
        assert set(line["robot"]) == {"x", "y", "yaw"}  # where the robot is now
    finally:
        code, printed = console.stop()
    assert code == 0, printed


def test_twenty_clicks_make_a_profile_that_retrains_from_the_page(page, workspace):
    shipped = shipped_weights_path()
    before = _sha(shipped)
    examples = workspace["folder"] / "profiles" / "alice" / "examples.jsonl"
    page.goto(f"{workspace['url']}/teach?profile=alice&relation=front")
    prompt = page.locator("#prompt")
    expect(prompt).to_have_text("Click the car in front of the building", timeout=PAGE_MS)
    # A click outside every object: said, nothing kept.
    _click_blank(page)
    expect(page.locator("#message")).to_contain_text("on no object")
    assert not examples.exists()
    # This person reads "in front of the building" as its far side, against the shipped model.
    for number in range(1, 21):
        page.locator("[data-object-id='far-car']").click()
        expect(page.locator("#answered")).to_have_text(str(number), timeout=PAGE_MS)
    kept = _lines(examples)
    assert len(kept) == 20
    assert {line["answer"] for line in kept} == {"far-car"}
    assert {line["text"].lower() for line in kept} == {FRONT}
    assert [line["split"] for line in kept].count("train") == 10
    assert all(0 < line["seconds"] < 600 for line in kept)
    front = page.locator("#counts-body tr[data-relation='front']")
    expect(front.locator(".train")).to_have_text("10")
    expect(front.locator(".heldout")).to_have_text("10")
    # "None fits" is kept too, as a line without an object.
    page.get_by_role("button", name="None fits").click()
    expect(page.locator("#answered")).to_have_text("21", timeout=PAGE_MS)
    assert _lines(examples)[-1]["answer"] is None
    expect(front.locator(".none")).to_have_text("1")

    scene = str(workspace["scenes"][0])
    ground = ["ground", "--json", "--no-path-cost", "--scene", scene, FRONT]
    done = run_tbsnav(ground)
    assert done.returncode == 0, done.stderr
    assert (
        json.loads(done.stdout)["goal"]["id"] == "near-car"
    )  # the shipped model: the car before the building

    page.get_by_role("button", name="Retrain my profile").click()
    expect(page.locator("#training-state")).to_have_attribute("data-state", "done", timeout=TRAIN_MS)
    row = page.locator("#comparison-body tr[data-relation='front']")
    expect(row.locator(".profile")).to_have_text("100%")
    expect(row.locator(".shipped")).to_have_text("0%")
    profile = workspace["folder"] / "profiles" / "alice"
    assert (profile / "relations.json").is_file()
    done = run_tbsnav(
        ["ground", "--json", "--no-path-cost", "--profile", str(profile), "--scene", scene, FRONT]
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["goal"]["id"] == "far-car"
    assert _sha(shipped) == before  # the shipped model is untouched


def _hand_plan(study: dict) -> tuple[dict, dict]:
    """Each participant's goal for each command, and their ratings, against the model's answers."""
    ids = [obj["id"] for obj in next(iter(study["scenes"].values()))["objects"]]
    model = {item["id"]: item["model"]["goal"] for item in study["commands"]}

    def other(item: str, skip: int = 0) -> str:
        return [i for i in ids if i != model[item]][skip]

    c1, c2, c3, c4 = model
    goals = {
        "p1": {c1: model[c1], c2: other(c2), c3: model[c3], c4: other(c4)},
        "p2": {c1: model[c1], c2: other(c2), c3: model[c3], c4: other(c4, 1)},
        "p3": {c1: other(c1), c2: model[c2], c3: model[c3], c4: None},
    }
    ratings = {
        "p1": {item: {"quickly": True, "covertly": True} for item in model},
        "p2": {item: {"quickly": True, "covertly": False} for item in model},
        "p3": {item: {"quickly": item == c3, "covertly": False} for item in model},
    }
    return goals, ratings


def _recorder(bodies: list[str]):
    """A route handler that passes the study page's requests on, keeping what the console answered."""

    def handle(route, _request) -> None:
        response = route.fetch()
        bodies.append(response.text())
        route.fulfill(response=response)

    return handle


def _answer(page: Page, item: str, goal: str | None, rating: dict[str, bool]) -> None:
    expect(page.locator("#command-text")).to_have_attribute("data-item", item, timeout=PAGE_MS)
    expect(page.locator("#step")).to_have_attribute("data-step", "goal")
    if goal is None:
        page.get_by_role("button", name="None fits").click()
    else:
        page.locator(f"[data-object-id='{goal}']").click()
    expect(page.locator("#step")).to_have_attribute("data-step", "rate", timeout=PAGE_MS)
    *first, last = rating
    for mode in first:
        box = page.locator(f".rating[data-mode='{mode}']")
        box.get_by_role("button", name="Conform" if rating[mode] else "Not conform", exact=True).click()
        expect(box.locator(f"button[data-conform='{str(rating[mode]).lower()}']")).to_have_attribute(
            "aria-pressed", "true", timeout=PAGE_MS
        )
    box = page.locator(f".rating[data-mode='{last}']")
    box.get_by_role("button", name="Conform" if rating[last] else "Not conform", exact=True).click()
    # The last rating done, the page goes on to the next command (or says it is all done).
    expect(page.locator("#command-text")).not_to_have_attribute("data-item", item, timeout=PAGE_MS)


def test_three_participants_give_the_report_a_hand_count_predicts(browser, workspace):
    study_path = workspace["study"]
    study = json.loads(study_path.read_text())
    goals, ratings = _hand_plan(study)
    items = [item["id"] for item in study["commands"]]
    seen: dict[str, list[str]] = {pid: [] for pid in goals}
    pages = {}
    devices = []
    for pid in goals:
        devices.append(device(browser))
        pages[pid] = next(devices[-1])
        pages[pid].route("**/study/*", _recorder(seen[pid]))
    try:
        for pid, page in pages.items():
            page.goto(f"{workspace['url']}/study")
            page.get_by_label("Participant id").fill(pid)
            page.get_by_role("button", name="Start").click()
            _answer(page, items[0], goals[pid][items[0]], ratings[pid][items[0]])
            # Reloaded mid-study: the page resumes at the next command, the first one kept.
            page.reload()
            expect(page.locator("#command-text")).to_have_attribute("data-item", items[1], timeout=PAGE_MS)
            for item in items[1:]:
                if pid == "p1" and item == items[2]:
                    # A click beside every object is said, and nothing is kept.
                    expect(page.locator("#command-text")).to_have_attribute(
                        "data-item", item, timeout=PAGE_MS
                    )
                    _click_blank(page)
                    expect(page.locator("#message")).to_contain_text("on no object")
                _answer(page, item, goals[pid][item], ratings[pid][item])
            expect(page.locator("#step")).to_have_attribute("data-step", "done", timeout=PAGE_MS)
            # Nothing the page was sent ever carried the model's answer.
            bodies = seen[pid]
            assert bodies and not any('"model"' in body or '"goal": "' in body for body in bodies)
            assert page.locator("[data-mark]:not([data-mark='yours'])").count() == 0

        # A second device under p1's id is refused, and p1's answers stay as they were.
        kept = (study_path.parent / "lab.answers" / "p1.json").read_text()
        intruder_device = device(browser)
        intruder = next(intruder_device)
        intruder.goto(f"{workspace['url']}/study?participant=p1")
        expect(intruder.locator("#message")).to_contain_text("already answering on another device")
        assert (study_path.parent / "lab.answers" / "p1.json").read_text() == kept
        devices.append(intruder_device)

        done = run_tbsnav(["study", "report", "--json", str(study_path)])
        assert done.returncode == 0, done.stderr
        table = json.loads(done.stdout)["table"]
        # By hand: simple c1 (model chosen by 2 of 3: best, valid), c2 (by 1 of 3: valid only);
        # complex c3 (all three: best, valid, consensus), c4 (nobody). Paths: quickly conform for 2
        # of 3 (best, valid), covertly for 1 of 3 (valid), c3 quickly for all 3 (consensus too).
        assert table["simple"] == {
            "commands": 2, "rated paths": 4, "best goal": 0.5, "valid goal": 1.0, "goal consensus": 0.0,
            "best mode": 0.5, "valid mode": 1.0, "mode consensus": 0.0,
        }  # fmt: skip
        assert table["complex"] == {
            "commands": 2, "rated paths": 4, "best goal": 0.5, "valid goal": 0.5, "goal consensus": 0.5,
            "best mode": 0.5, "valid mode": 1.0, "mode consensus": 0.25,
        }  # fmt: skip
        done = run_tbsnav(["study", "report", str(study_path)])
        assert done.returncode == 0, done.stderr
        text = done.stdout
        assert re.search(r"Best goal\s+50%\s+80%\s+50%\s+80%", text), text
        assert re.search(r"Valid goal\s+100%\s+100%\s+50%\s+100%", text), text

        # A hand edit that breaks one command: the page and the report name it, the rest stands.
        edited = json.loads(study_path.read_text())
        edited["commands"][3]["text"] = "Navigate to the car behnid the grass"
        study_path.write_text(json.dumps(edited))
        pages["p1"].reload()
        expect(pages["p1"].locator("#problems")).to_contain_text("does not parse")
        expect(pages["p1"].locator("#problems")).to_contain_text("behnid")
        done = run_tbsnav(["study", "report", str(study_path)])
        assert done.returncode == 0, done.stderr
        assert "left out" in done.stdout and "c4" in done.stdout
        assert items[3] in json.loads((study_path.parent / "lab.answers" / "p1.json").read_text())["goals"]
    finally:
        for opened in devices:
            with pytest.raises(StopIteration):
                next(opened)
