"""The web console in a real browser (Debian's Chromium, driven by Playwright) against a live system: the
paper's commands on the default scene; observe and search on a scene sensed by the simulated LADAR."""

from __future__ import annotations

import os
import re
import signal
from collections.abc import Iterator

import pytest
import zenoh
from playwright.sync_api import Page, expect, sync_playwright
from support import REPO, RunningSystem, bus_flags, client_config, free_port, start_system
from views_clients import REPLY_MS, gateway_chip, send_on_page, type_on_page

from bench.views import chromium, start_view
from common import codec, messages
from common.keys import Keys

pytestmark = pytest.mark.e2e

PAPER_COMMAND = "Navigate covertly around the building to the car left of the fire hydrant"
"""The command of the paper's introduction."""

AMBIGUOUS = "navigate to the car"
"""Five cars of close probability in the default scene: the gateway asks which."""

MISSPELT = "Navigate to the car behnid the grass"


BACK_S = 30_000
"""Deadline (ms) for a killed gateway to be restarted by `tbsnav up` and seen alive by the page."""

SCREENSHOT = REPO / os.environ.get("TBSNAV_SCREENSHOT", "out/console.png")
"""Where the test saves the page; `make screenshot` points it at the README's docs/img/console.png."""


@pytest.fixture(scope="module")
def live(tmp_path_factory) -> Iterator[RunningSystem]:
    """A system of its own (a test here kills its gateway); its stop must still be clean."""
    running = start_system(tmp_path_factory.mktemp("console-system"))
    yield running
    code, out = running.stop()
    assert code == 0, out


@pytest.fixture(scope="module")
def console_url(live) -> Iterator[str]:
    """`tbsnav console` on a free port, a client of the live system; SIGTERM ends it with 0."""
    console = start_view("console", ["--port", "0", *bus_flags(live.endpoint, live.robot)])
    yield console.url
    code, printed = console.stop()
    assert code == 0, printed
    assert "Traceback" not in printed, printed


ACTIONS_SCENE = REPO / "tests" / "data" / "actions" / "person_behind_building.json"
"""A person hidden behind a building: found only after driving round it."""

SEARCH_MS = 180_000
"""Deadline (ms) for a search's answer on the page (it drives the robot round the building)."""


@pytest.fixture(scope="module")
def actions_console_url(tmp_path_factory) -> Iterator[str]:
    """`tbsnav console` against a system of its own on the person scene, sensed by the simulated LADAR,
    the executive driving at 5 m/s. Perception senses, but navigate and observe are planned once (not
    `--sensed`, which drives them in the loop): the page draws an observe's view from planning's."""
    running = start_system(
        tmp_path_factory.mktemp("console-actions"),
        "--scene",
        str(ACTIONS_SCENE),
        "--with",
        "perception=--sensed",
        "--with",
        "executive=--speed=5",
    )
    try:
        console = start_view("console", ["--port", "0", *bus_flags(running.endpoint, running.robot)])
        yield console.url
        code, printed = console.stop()
        assert code == 0 and "Traceback" not in printed, printed
    finally:
        code, out = running.stop()
    assert code == 0, out


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with sync_playwright() as playwright:
        context = chromium(playwright, tmp_path_factory.mktemp("chromium-profile"))
        yield context
        context.close()


def _opened(browser, url: str) -> Iterator[Page]:
    """The console's page, once it shows the gateway alive; any script error fails the test."""
    opened = browser.new_page()
    errors: list[str] = []
    opened.on("pageerror", lambda error: errors.append(str(error)))
    opened.goto(url)
    expect(gateway_chip(opened)).to_have_class(re.compile(r"\balive\b"), timeout=BACK_S)
    yield opened
    opened.close()
    assert errors == []


@pytest.fixture
def page(browser, console_url) -> Iterator[Page]:
    """The console's page on the default scene."""
    yield from _opened(browser, console_url)


@pytest.fixture
def actions_page(browser, actions_console_url) -> Iterator[Page]:
    """The console's page on the person scene."""
    yield from _opened(browser, actions_console_url)


def test_the_papers_command_gets_an_ok_and_its_path_on_the_map(page):
    reply = send_on_page(page, PAPER_COMMAND)
    expect(reply).to_have_class(re.compile(r"\bok\b"))
    expect(reply.locator(".status")).to_have_text("ok")
    expect(reply.locator(".message")).to_contain_text("Navigating covertly to the car")
    waypoints = int(
        re.search(r"path: (\d+) waypoints", reply.locator(".details").first.inner_text()).group(1)
    )
    path = page.locator("#path polyline.path")
    expect(path).to_have_count(1, timeout=REPLY_MS)
    assert len(path.get_attribute("points").split()) == waypoints >= 2
    expect(page.locator("#marks .goal-mark")).to_have_count(1)
    expect(page.locator("#marks .landmark-mark")).to_have_count(1)  # around the building
    assert page.locator("#goal-distribution .candidate-fill").count() >= 2
    expect(page.locator("#robot")).to_have_count(1)
    expect(page.locator("#scale-bar text")).to_have_text(re.compile(r"^\d+ m$"))
    expect(page.locator("#legend")).to_contain_text("planned path")
    # Hovering an object names it and its label's probability.
    page.locator("#objects polygon[data-id='5']").hover()
    expect(page.locator("#tooltip")).to_be_visible()
    expect(page.locator("#tooltip")).to_contain_text(re.compile(r"object 5: building \d\.\d\d"))
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    page.mouse.move(0, 0)
    page.screenshot(path=str(SCREENSHOT))
    assert SCREENSHOT.read_bytes().startswith(b"\x89PNG")
    # The cost map of the plan, asked from planning when switched on.
    page.get_by_label("cost map of the last plan").check()
    expect(page.locator("#costmap")).to_have_count(1, timeout=REPLY_MS)
    page.get_by_label("cost map of the last plan").uncheck()
    expect(page.locator("#costmap")).to_have_count(0)
    # Up recalls what was sent.
    box = page.get_by_role("textbox", name="Command")
    box.press("ArrowUp")
    expect(box).to_have_value(PAPER_COMMAND)
    box.press("ArrowDown")
    expect(box).to_have_value("")


def test_an_ambiguous_command_is_answered_by_clicking_a_candidate_or_typing_its_number(page):
    reply = send_on_page(page, AMBIGUOUS)
    expect(reply).to_have_class(re.compile(r"\bclarify\b"))
    buttons = reply.locator("button.candidate")
    assert buttons.count() >= 2
    chosen = buttons.nth(1).get_attribute("data-id")
    buttons.nth(1).click()
    answered = page.locator("#history .entry").last
    expect(answered.locator(".said")).to_have_text("2")
    expect(answered.locator(".reply")).to_have_class(re.compile(r"\bok\b"), timeout=REPLY_MS)
    expect(answered.locator(".message")).to_contain_text(f"object {chosen},")
    expect(page.locator("#map-info")).to_contain_text(f"to {chosen}", timeout=REPLY_MS)
    # Typing the number answers as well.
    reply = send_on_page(page, AMBIGUOUS)
    expect(reply).to_have_class(re.compile(r"\bclarify\b"))
    first = reply.locator("button.candidate").first.get_attribute("data-id")
    reply = send_on_page(page, "1")
    expect(reply).to_have_class(re.compile(r"\bok\b"))
    expect(reply.locator(".message")).to_contain_text(f"object {first},")


def test_a_syntax_error_shows_the_caret_under_the_misspelt_word(page):
    reply = send_on_page(page, MISSPELT)
    expect(reply).to_have_class(re.compile(r"\berror\b"))
    expect(reply.locator(".message")).to_contain_text("did you mean 'behind'")
    caret = reply.locator(".caret")
    expect(caret).to_be_visible()
    # On screen, the caret stands under the first letter of the misspelt word.
    left = reply.locator(".message").evaluate(
        """(pre) => {
          const box = (node, at) => { const r = document.createRange(); r.setStart(node, at);
            r.setEnd(node, at + 1); return r.getBoundingClientRect().left; };
          const mark = pre.querySelector(".caret").firstChild;
          const echo = mark.parentNode.previousSibling.previousSibling;  // the line above (then a newline)
          const word = echo.textContent.indexOf("behnid");
          return [box(echo, word), box(mark, mark.textContent.indexOf("^"))];
        }"""
    )
    assert abs(left[0] - left[1]) < 1.0, left


def test_the_map_follows_the_robot_when_it_is_placed(page, live):
    with zenoh.open(client_config(live.endpoint)) as session:
        placed = messages.RobotPose(stamp_ns=codec.now_ns(), source="test", x=4.5, y=2.0, yaw=0.0)
        session.put(Keys(live.robot).pose_set, codec.encode(placed))
        expect(page.locator("#map-info")).to_contain_text("robot at (4.5, 2.0), heading 0°", timeout=REPLY_MS)
        back = messages.RobotPose(stamp_ns=codec.now_ns(), source="test", x=10.0, y=0.0, yaw=1.5708)
        session.put(Keys(live.robot).pose_set, codec.encode(back))
        expect(page.locator("#map-info")).to_contain_text(
            "robot at (10.0, 0.0), heading 90°", timeout=REPLY_MS
        )


def test_the_page_says_when_the_gateway_is_gone_and_recovers_when_it_returns(page, live):
    banner = page.locator("#gateway-banner")
    expect(banner).to_be_hidden()
    os.kill(live.pids["gateway"], signal.SIGKILL)
    expect(banner).to_be_visible(timeout=REPLY_MS)
    expect(banner).to_contain_text("gateway is not reachable")
    expect(gateway_chip(page)).to_have_text("gateway down")
    # `tbsnav up` restarts it; the page sees the token come back and commands work again.
    expect(banner).to_be_hidden(timeout=BACK_S)
    expect(gateway_chip(page)).to_have_class(re.compile(r"\balive\b"))
    reply = send_on_page(page, PAPER_COMMAND)
    expect(reply).to_have_class(re.compile(r"\bok\b"))


def test_the_page_says_when_the_console_is_gone_and_reconnects_to_a_new_one(browser, live):
    port = str(free_port())
    flags = ["--port", port, *bus_flags(live.endpoint, live.robot)]
    first = start_view("console", flags)
    opened = browser.new_page()
    try:
        opened.goto(first.url)
        expect(gateway_chip(opened)).to_have_class(re.compile(r"\balive\b"), timeout=BACK_S)
        reply = send_on_page(opened, AMBIGUOUS)
        expect(reply).to_have_class(re.compile(r"\bclarify\b"))
        worlds = opened.evaluate("() => window.tbsnavStats.worlds.length")
        assert first.stop()[0] == 0
        banner = opened.locator("#connection-banner")
        expect(banner).to_be_visible(timeout=REPLY_MS)
        reply = send_on_page(opened, "1")  # nowhere to send it: said at once, not lost silently
        expect(reply).to_have_class(re.compile(r"\berror\b"))
        expect(reply.locator(".message")).to_contain_text("not connected")
        second = start_view("console", flags)
        try:
            expect(banner).to_be_hidden(timeout=BACK_S)
            # The new console sends the current state at once: the world arrives and is drawn again.
            opened.wait_for_function(f"() => window.tbsnavStats.worlds.length > {worlds}", timeout=REPLY_MS)
            reply = send_on_page(opened, PAPER_COMMAND)
            expect(reply).to_have_class(re.compile(r"\bok\b"))
        finally:
            assert second.stop()[0] == 0
    finally:
        opened.close()


def test_observe_draws_the_vantage_pose_its_line_of_sight_and_says_how_much_it_sees(actions_page):
    reply = send_on_page(actions_page, "observe the car")
    expect(reply).to_have_class(re.compile(r"\bok\b"))
    expect(reply.locator(".message")).to_contain_text(re.compile(r"sees \d+% of"))
    expect(reply.locator(".view-details")).to_contain_text(
        re.compile(r"view: from \(.+\) facing -?\d+°, \d+% of")
    )
    vantage = actions_page.locator("#view #vantage")
    expect(vantage).to_have_count(1, timeout=REPLY_MS)
    expect(actions_page.locator("#view #line-of-sight")).to_have_count(1)
    expect(actions_page.locator("#view .mark-text")).to_have_text(re.compile(r"^sees \d+%$"))
    expect(actions_page.locator("#map-info")).to_contain_text(re.compile(r"vantage sees \d+% of"))
    # The path ends at the vantage pose: the marker's tip is near the path's last point.
    path_end = actions_page.locator("#path polyline.path").get_attribute("points").split()[-1]
    tip = vantage.get_attribute("points").split()[0]
    end_x, end_y = map(float, path_end.split(","))
    tip_x, tip_y = map(float, tip.split(","))
    assert abs(end_x - tip_x) < 3 and abs(end_y - tip_y) < 3, (path_end, tip)
    expect(actions_page.locator("#legend")).to_contain_text("vantage pose and line of sight")


def test_a_search_shows_its_progress_and_its_path_and_finds_the_hidden_person(actions_page):
    entry = type_on_page(actions_page, "search for the person behind the building")
    expect(entry.locator(".progress-note")).to_contain_text("searching; progress follows")
    # Progress lines come while the search runs, with its path driven so far and where it goes next.
    expect(entry.locator(".progress-line").first).to_have_text(re.compile(r"^step 1: "), timeout=SEARCH_MS)
    expect(actions_page.locator("#search #driven")).to_have_count(1, timeout=REPLY_MS)
    # The observe before it is no longer drawn (planning still replans it as the sensed world grows).
    expect(actions_page.locator("#view")).to_have_count(0)
    expect(actions_page.locator("#path")).to_have_count(0)
    expect(actions_page.locator("#map-info")).to_contain_text(
        re.compile(r"search (step \d+|found \w+): \d+% covered")
    )
    reply = entry.locator(".reply")
    expect(reply).to_have_class(re.compile(r"\bok\b"), timeout=SEARCH_MS)
    expect(reply.locator(".message")).to_contain_text(
        re.compile(r"Found a person, object \w+, behind building")
    )
    steps = [
        int(step)
        for step in entry.locator(".progress-line").evaluate_all("(ls) => ls.map((l) => l.dataset.step)")
    ]
    assert steps == list(range(1, len(steps) + 1)) and len(steps) >= 2, steps
    # The result: the path driven (the reply's), the person ringed, no next vantage point.
    expect(actions_page.locator("#search #found")).to_have_count(1, timeout=REPLY_MS)
    expect(actions_page.locator("#search #next-vantage")).to_have_count(0)
    waypoints = int(
        re.search(r"path: (\d+) waypoints", reply.locator(".details").first.inner_text()).group(1)
    )
    driven = actions_page.locator("#search #driven").get_attribute("points").split()
    assert len(driven) == waypoints >= 2
    expect(actions_page.locator("#map-info")).to_contain_text(re.compile(r"search found \w+"))
    shot = SCREENSHOT.with_name("console-search.png")
    shot.parent.mkdir(parents=True, exist_ok=True)
    actions_page.screenshot(path=str(shot))
    assert shot.read_bytes().startswith(b"\x89PNG")


def test_the_stop_button_cancels_a_running_search(actions_page):
    entry = type_on_page(actions_page, "search for the fire hydrant behind the building")
    expect(entry.locator(".progress-line").first).to_be_visible(timeout=SEARCH_MS)
    # Running, it heads for its next vantage point, ringed on the map with the share covered.
    expect(actions_page.locator("#search #next-vantage")).to_have_count(1)
    expect(actions_page.locator("#search .mark-text")).to_have_text(re.compile(r"^next · \d+% covered$"))
    actions_page.get_by_role("button", name="Stop").click()
    stopped = actions_page.locator("#history .entry").last
    expect(stopped.locator(".said")).to_have_text("/stop")
    expect(stopped.locator(".reply .message")).to_have_text("stop sent", timeout=REPLY_MS)
    reply = entry.locator(".reply")
    expect(reply).to_have_class(re.compile(r"\berror\b"), timeout=SEARCH_MS)
    expect(reply.locator(".message")).to_contain_text(re.compile(r"^Search cancelled after "))
    expect(reply.locator(".message")).to_contain_text("no fire hydrant found")
    expect(actions_page.locator("#map-info")).to_contain_text("search cancelled")
    # Typed, /stop does the same (with no search running, it is only sent).
    reply = send_on_page(actions_page, "/stop")
    expect(reply.locator(".message")).to_have_text("stop sent")
