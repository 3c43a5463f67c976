"""Each service, built as its command line builds it, declares exactly what deploy/system.toml says."""

from __future__ import annotations

import argparse
import importlib

import pytest

from common.bus import add_zenoh_arguments
from common.system import load_system

pytestmark = pytest.mark.integration

SERVICES = [s.name for s in load_system().services]


def service_class(module: str, name: str):
    classes = [
        value
        for value in vars(importlib.import_module(module)).values()
        if isinstance(value, type) and getattr(value, "name", None) == name and hasattr(value, "declare")
    ]
    assert len(classes) == 1, f"{module} should define one Service named {name}"
    return classes[0]


@pytest.mark.parametrize("name", SERVICES)
def test_service_declares_what_the_system_declares(name, session_factory, keys, tmp_path):
    participant = load_system().service(name)
    cls = service_class(participant.module, name)
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    cls.add_arguments(parser)
    flags = {"recorder": ["-o", str(tmp_path)]}.get(name, [])  # the recorder's file, out of the checkout
    service = cls.from_arguments(session_factory(), keys, parser.parse_args(flags))
    service.declare()
    declared = {
        (kind, endpoint.key)
        for kind in ("publishes", "subscribes", "answers", "watches")
        for endpoint in getattr(participant, kind)
    }
    used = {(kind, key) for kind, key in service.declared if kind != "asks"}
    assert used == declared
    # Asking is lazy (on start, or per command); what a service may ask is checked by the Node.
    service.stop()
