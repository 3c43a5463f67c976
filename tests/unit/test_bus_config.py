"""Session configuration from Zenoh's usual flags, ZENOH_CONFIG and deploy/local.json5."""

from __future__ import annotations

import argparse
import json

import pytest

from common.bus import add_zenoh_arguments, zenoh_config
from common.system import deploy_path

pytestmark = pytest.mark.unit


def get(conf, key):
    return json.loads(conf.get_json(key))


def parse(argv):
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return parser.parse_args(argv)


def test_default_is_the_local_deployment(monkeypatch):
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    conf = zenoh_config(parse([]))
    assert get(conf, "mode") == "client"
    assert get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get(conf, "scouting/multicast/enabled") is False


def test_flags_override_the_file_in_order(monkeypatch):
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    endpoints = ["-e", "tcp/10.0.0.1:7447", "-e", "tcp/10.0.0.2:7447", "-l", "tcp/127.0.0.1:9000"]
    scouting = ["--cfg", "scouting/multicast/enabled:true", "--no-multicast-scouting"]
    args = parse(["-m", "peer", *endpoints, *scouting, "--robot", "r2"])
    conf = zenoh_config(args)
    assert get(conf, "mode") == "peer"
    assert get(conf, "connect/endpoints") == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:9000"]
    # --cfg comes last, so it wins over --no-multicast-scouting.
    assert get(conf, "scouting/multicast/enabled") is True
    assert args.robot == "r2"


def test_zenoh_config_environment_and_explicit_file(monkeypatch, tmp_path):
    custom = tmp_path / "custom.json5"
    custom.write_text('{ mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:1234"] } }')
    monkeypatch.setenv("ZENOH_CONFIG", str(custom))
    assert get(zenoh_config(parse([])), "connect/endpoints") == ["tcp/127.0.0.1:1234"]
    router = str(deploy_path("router.json5"))
    assert get(zenoh_config(parse(["-c", router])), "mode") == "router"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--cfg", "no-colon"], "--cfg 'no-colon': expected KEY:JSON5"),
        (["--cfg", "mode:[not json"], "--cfg: cannot set mode"),
        (["-c", "/nonexistent/z.json5"], "cannot read Zenoh configuration /nonexistent/z.json5"),
        (["-e", "not an endpoint"], "-e: cannot set connect/endpoints"),
    ],
)
def test_bad_values_name_the_flag(argv, message):
    with pytest.raises(ValueError) as caught:
        zenoh_config(parse(argv))
    assert message in str(caught.value)


def test_deploy_configs_are_valid_json5_for_zenoh():
    for name in ("router.json5", "local.json5", "robot.json5", "laptop.json5"):
        conf = zenoh_config(parse(["-c", str(deploy_path(name))]))
        assert get(conf, "scouting/multicast/enabled") is False, name
        assert get(conf, "mode") in ("router", "client"), name
