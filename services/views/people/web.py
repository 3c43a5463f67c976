"""The console's teach and study pages (``/teach?profile=NAME``, ``/study``) and their JSON requests.

Mounted on the console's aiohttp application (its token and Host checks apply); the pages draw with the
console's own map code (``map.js``). Retraining runs ``tbsnav train relations --profile`` as a child
process, so the server goes on answering while it runs.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import secrets
import sys
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from aiohttp import web

from common.errors import UserError
from common.scene import Scene
from common.world import world_from_scene
from services.grounding.relations import LEARNED_RELATIONS
from services.views.people import study as studies
from services.views.people.teach import ENOUGH, TeachBook, compare_with_shipped, counts
from services.views.state import world_picture

__all__ = ["PAGE_FILES", "People", "PeopleSettings"]

log = logging.getLogger("tbsnav.people")

PAGE_FILES = {
    "teach.html": "text/html",
    "study.html": "text/html",
    "people.js": "text/javascript",
    "people.css": "text/css",
}
"""The pages' own files (the map's code and the console's style come from the console)."""

_LOG_LINES = 40
"""Lines of the training's output kept to show on the page."""

_MAX_BODY = 64 * 1024
"""Largest request a page sends (an answer is a few dozen bytes)."""


@dataclass(frozen=True)
class PeopleSettings:
    """What the pages work on: scene files to teach on (else the live world), the folder of profiles
    (else ``$TBSNAV_PROFILES`` or ``./profiles``), and the study file (none: ``/study`` says how to make
    one)."""

    teach_scenes: Sequence[Scene] = ()
    profiles: Path | None = None
    study: Path | None = None


@dataclass
class _Training:
    state: str = "idle"
    log: list[str] = field(default_factory=list)
    comparison: dict[str, Any] | None = None
    message: str = ""


class People:
    """The teach and study pages of one console."""

    def __init__(
        self, settings: PeopleSettings, live_scene: Callable[[], Scene | None] | None = None
    ) -> None:
        self.settings = settings
        self.book = TeachBook(settings.profiles, settings.teach_scenes, live_scene)
        folder = resources.files("services.views.people") / "static"
        self.files = {name: (folder / name).read_bytes() for name in PAGE_FILES}
        self.training: dict[str, _Training] = {}
        self._tasks: set[asyncio.Task[Any]] = set()

    def add_routes(self, app: web.Application) -> None:
        """Mount the pages, their files and their requests."""
        app.router.add_get("/teach", self._page("teach.html"))
        app.router.add_get("/study", self._page("study.html"))
        for name in ("people.js", "people.css"):
            app.router.add_get(f"/{name}", self._page(name))
        app.router.add_get("/teach/prompt", self._json(self._prompt))
        app.router.add_post("/teach/answer", self._json(self._answer))
        app.router.add_get("/teach/status", self._json(self._status))
        app.router.add_post("/teach/train", self._json(self._train))
        app.router.add_get("/study/state", self._json(self._study_state))
        app.router.add_post("/study/goal", self._json(self._study_goal))
        app.router.add_post("/study/rate", self._json(self._study_rate))

    async def close(self) -> None:
        """End the trainings still running (their children with them)."""
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    # -- plumbing --
    def _page(self, name: str) -> Callable[[web.Request], Awaitable[web.Response]]:
        async def serve(_request: web.Request) -> web.Response:
            response = web.Response(body=self.files[name], content_type=PAGE_FILES[name], charset="utf-8")
            if name.endswith(".html"):
                response.headers["Content-Security-Policy"] = (
                    "default-src 'self'; img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'"
                )
            return response

        return serve

    def _json(
        self, handler: Callable[[web.Request, dict[str, Any]], Awaitable[Any]]
    ) -> Callable[[web.Request], Awaitable[web.Response]]:
        async def serve(request: web.Request) -> web.Response:
            body: dict[str, Any] = {}
            if request.method == "POST":
                origin = request.headers.get("Origin")
                if origin is not None and origin != f"{request.scheme}://{request.host}":
                    return web.json_response(
                        {"error": f"a page from {origin} may not answer here"}, status=403
                    )
                if request.content_type != "application/json":
                    return web.json_response({"error": "send the answer as JSON"}, status=415)
                text = await request.text()
                try:
                    body = json.loads(text) if len(text) <= _MAX_BODY else None
                except json.JSONDecodeError as error:
                    return web.json_response({"error": f"not JSON: {error.msg}"}, status=400)
                if not isinstance(body, dict):
                    return web.json_response({"error": "expected a JSON object"}, status=400)
            try:
                return web.json_response(await handler(request, body))
            except UserError as error:
                return web.json_response({"error": str(error)}, status=400)

        return serve

    # -- teach --
    def _profile(self, request: web.Request, body: dict[str, Any]) -> str:
        profile = body.get("profile", request.query.get("profile", ""))
        if not isinstance(profile, str) or not profile:
            raise UserError("say whose profile this is: open /teach?profile=NAME (e.g. /teach?profile=alice)")
        self.book.folder(profile)  # a bad name is refused here, with what to use
        return profile

    def _counts(self, profile: str) -> dict[str, Any]:
        return {"counts": counts(self.book.examples_file(profile)), "enough": ENOUGH}

    async def _prompt(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        profile = self._profile(request, body)
        wanted = request.query.get("relation")
        relations = tuple(wanted.split(",")) if wanted else LEARNED_RELATIONS
        prompt = self.book.next_prompt(profile, relations)
        world = world_from_scene(prompt.scene)
        return {
            "prompt": {
                "token": prompt.token,
                "words": prompt.words,
                "relation": prompt.relation,
                "split": prompt.split,
            },
            "world": world_picture(world),
            "pose": {"x": prompt.robot.x, "y": prompt.robot.y, "yaw": prompt.robot.yaw},
            "file": str(self.book.examples_file(profile)),
            **self._counts(profile),
        }

    async def _answer(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        profile = self._profile(request, body)
        answer = body.get("answer")
        if answer is not None and not isinstance(answer, str):
            raise UserError("an answer is an object's id, or null for 'none fits'")
        kept = self.book.answer(profile, str(body.get("token", "")), answer, body.get("seconds"))
        return {**kept, **self._counts(profile)}

    async def _status(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        profile = self._profile(request, body)
        training = self.training.get(profile, _Training())
        return {
            **self._counts(profile),
            "training": {
                "state": training.state,
                "log": training.log[-_LOG_LINES:],
                "comparison": training.comparison,
                "message": training.message,
            },
        }

    async def _train(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        profile = self._profile(request, body)
        table = counts(self.book.examples_file(profile))
        ready = [relation for relation, row in table.items() if row["train"] >= ENOUGH]
        if not ready:
            have = ", ".join(f"{relation} {row['train']}" for relation, row in table.items() if row["train"])
            raise UserError(
                f"no relation has {ENOUGH} training answers yet: answer more prompts first "
                f"({have or 'none yet'})"
            )
        current = self.training.get(profile)
        if current is not None and current.state == "running":
            raise UserError("this profile is being trained already: wait for it to finish")
        training = _Training(
            "running", [f"training {', '.join(ready)} (the others keep the shipped weights)"]
        )
        self.training[profile] = training
        task = asyncio.ensure_future(self._run_training(profile, training))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return await self._status(request, {"profile": profile})

    async def _run_training(self, profile: str, training: _Training) -> None:
        folder = self.book.folder(profile)
        process = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "services.cli",
            "train",
            "relations",
            "--profile",
            str(folder.resolve()),
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
        )
        try:
            assert process.stdout is not None
            async for line in process.stdout:
                training.log.append(line.decode("utf-8", "replace").rstrip())
            code = await process.wait()
        except asyncio.CancelledError:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
            await process.wait()
            raise
        if code != 0:
            training.state = "failed"
            training.message = f"training failed (exit {code}): " + (training.log[-1] if training.log else "")
            return
        try:
            training.comparison = await asyncio.get_running_loop().run_in_executor(
                None, compare_with_shipped, folder / "examples.jsonl", folder / "relations.json"
            )
        except (UserError, OSError) as error:
            training.state = "failed"
            training.message = f"trained, but the held-out comparison failed: {error}"
            return
        training.state = "done"
        training.message = f"trained: {folder / 'relations.json'}"

    # -- study --
    def _study(self) -> studies.Study:
        if self.settings.study is None:
            raise UserError(
                "this console has no study: make one with `tbsnav study new FILE ...` and start the console "
                "with --study FILE"
            )
        return studies.load_study(self.settings.study)  # read afresh: a hand edit shows at once

    @staticmethod
    def _participant(request: web.Request, body: dict[str, Any]) -> tuple[str, str]:
        participant = body.get("participant", request.query.get("participant", ""))
        device = body.get("device", request.query.get("device", ""))
        if not isinstance(participant, str) or not participant:
            raise UserError("type the participant id the organiser gave you")
        if not isinstance(device, str):
            raise UserError("this page has no device key: reload it")
        return participant, device

    async def _study_state(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        study = self._study()
        participant, device = self._participant(request, body)
        answers = studies.claim(study, participant, device)
        return self._study_view(study, answers)

    @staticmethod
    def _study_view(study: studies.Study, answers: dict[str, Any]) -> dict[str, Any]:
        return {
            "study": study.name,
            "participant": answers["participant"],
            "modes": list(studies.MODES),
            "problems": list(study.problems),
            "items": [studies.participant_view(study, item, answers) for item in study.items],
            "scenes": {
                name: {
                    "world": world_picture(world_from_scene(scene)),
                    "pose": {"x": scene.robot.x, "y": scene.robot.y, "yaw": scene.robot.yaw},
                }
                for name, scene in study.scenes.items()
            },
        }

    async def _study_goal(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        study = self._study()
        participant, device = self._participant(request, body)
        goal = body.get("goal")
        if goal is not None and not isinstance(goal, str):
            raise UserError("a goal is an object's id, or null for 'none fits'")
        answers = studies.mark_goal(
            study, participant, device, str(body.get("item", "")), goal, body.get("seconds")
        )
        return self._study_view(study, answers)

    async def _study_rate(self, request: web.Request, body: dict[str, Any]) -> dict[str, Any]:
        study = self._study()
        participant, device = self._participant(request, body)
        answers = studies.rate_mode(
            study,
            participant,
            device,
            str(body.get("item", "")),
            str(body.get("mode", "")),
            body.get("conform"),
        )
        return self._study_view(study, answers)


def new_device_key() -> str:
    """A random key a page keeps to tell its participant's device from another's (tests use it)."""
    return secrets.token_hex(12)
