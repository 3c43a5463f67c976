"""Fixtures shared by every test tier: a Zenoh router on a free loopback port, sessions, unique keys."""

from __future__ import annotations

import os

# Every sender decodes what it sends, in this process and in the services the tests start (production
# leaves it to the receivers): a message no receiver would accept fails at its sender.
os.environ["TBSNAV_CHECK_SENT"] = "1"

import uuid
from collections.abc import Callable, Iterator

import pytest
import zenoh
from support import client_config, free_port, router_config

from common import codec
from common.keys import Keys

codec.CHECK_SENT = True  # in case a plugin imported the codec before this file set the variable


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> None:
    """Every numba kernel compiled into numba's on-disk cache before the first test (`make install`'s
    `tbsnav kernels` has done it, so this only loads them, a second or two; a bare pytest on a fresh
    checkout compiles them here). So no test, and no service process a test starts, compiles in its
    middle, and a test that times something never times a compile."""
    from services.pipeline.kernels import warm

    warm()


@pytest.fixture(scope="session")
def router_endpoint() -> Iterator[str]:
    """A Zenoh router in this process on a free loopback port, for the whole test session."""
    zenoh.init_log_from_env_or("error")
    for _ in range(5):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        try:
            router = zenoh.open(router_config(endpoint))
        except zenoh.ZError:
            continue  # the port was taken between probing and binding
        break
    else:
        raise RuntimeError("could not start a test router on loopback")
    with router:
        yield endpoint


@pytest.fixture
def session_factory(router_endpoint: str) -> Iterator[Callable[[], zenoh.Session]]:
    """Open client sessions to the test router; all are closed when the test ends."""
    sessions: list[zenoh.Session] = []

    def open_session() -> zenoh.Session:
        session = zenoh.open(client_config(router_endpoint))
        sessions.append(session)
        return session

    yield open_session
    for session in reversed(sessions):
        session.close()


@pytest.fixture
def keys() -> Keys:
    """Keys of a robot id unique to the test, so that tests sharing the router never cross."""
    return Keys(f"t{uuid.uuid4().hex[:12]}")
