"""Sensor settings: the file format, its errors, and the flags that override it."""

from __future__ import annotations

import argparse
import json

import pytest

from services.perception.classifier import ConfusionError, default_classifier
from services.perception.config import (
    SENSOR_FORMAT,
    SensorConfig,
    SensorConfigError,
    default_sensor_config_path,
    load_sensor_config,
    parse_sensor_config,
    sensor_config_from_arguments,
)
from services.perception.flags import add_sensor_arguments

pytestmark = pytest.mark.unit


def flags(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_sensor_arguments(parser)
    return parser.parse_args(list(argv))


def test_a_file_sets_sections_and_names_a_confusion_beside_it(tmp_path):
    confusion = {"format": "tbsnav.confusion/1", "labels": ["Car", "Tree"], "rows": {"Car": {"Car": 1}}}
    (tmp_path / "mine.json").write_text(json.dumps(confusion))
    document = {
        "format": SENSOR_FORMAT,
        "lidar": {"beams": 90, "max_range_m": 12},
        "clustering": {"radius_m": 0.3},
        "tracking": {"gate_m": 0.0},
        "confusion": "mine.json",
    }
    (tmp_path / "sensor.json").write_text(json.dumps(document))
    config = load_sensor_config(tmp_path / "sensor.json")
    assert config.lidar.beams == 90 and config.lidar.max_range_m == 12.0
    assert config.lidar.range_noise_m == SensorConfig().lidar.range_noise_m
    assert config.clustering.radius_m == 0.3 and config.tracking.gate_m == 0.0
    assert config.classifier is not None and config.classifier.labels == ("Car", "Tree")


def test_the_shipped_example_is_the_defaults():
    config = load_sensor_config(default_sensor_config_path())
    assert (config.lidar, config.clustering, config.tracking) == (
        SensorConfig().lidar,
        SensorConfig().clustering,
        SensorConfig().tracking,
    )
    assert config.classifier is not None and config.classifier.labels == default_classifier().labels


@pytest.mark.parametrize(
    ("document", "words"),
    [
        ([], "top level"),
        ({"format": "x"}, "format"),
        ({"format": SENSOR_FORMAT, "radar": {}}, "radar: unknown field"),
        ({"format": SENSOR_FORMAT, "lidar": {"beamz": 3}}, r"lidar\.beamz: unknown setting"),
        ({"format": SENSOR_FORMAT, "lidar": {"beams": 2.5}}, r"lidar\.beams: expected an integer"),
        ({"format": SENSOR_FORMAT, "lidar": {"beams": True}}, r"lidar\.beams: expected an integer"),
        (
            {"format": SENSOR_FORMAT, "lidar": {"max_range_m": "far"}},
            r"lidar\.max_range_m: expected a finite",
        ),
        ({"format": SENSOR_FORMAT, "lidar": {"fov_deg": 0}}, "lidar: fov_deg must be"),
        ({"format": SENSOR_FORMAT, "clustering": []}, "clustering: expected an object"),
        ({"format": SENSOR_FORMAT, "tracking": {"link_m": -1}}, "link_m must be"),
        ({"format": SENSOR_FORMAT, "confusion": 3}, "confusion: expected"),
    ],
)
def test_bad_settings_are_refused_naming_the_field(document, words):
    with pytest.raises(SensorConfigError, match=words):
        parse_sensor_config(document, "s.json")


def test_an_inline_bad_confusion_names_itself():
    with pytest.raises(ConfusionError, match=r"s.json: confusion: labels"):
        parse_sensor_config(
            {"format": SENSOR_FORMAT, "confusion": {"format": "tbsnav.confusion/1"}}, "s.json"
        )


def test_flags_override_the_file_and_bad_flags_are_user_errors(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"format": SENSOR_FORMAT, "lidar": {"beams": 90, "fov_deg": 180}}))
    config = sensor_config_from_arguments(
        flags("--sensor-config", str(path), "--beams", "30", "--range-noise", "0")
    )
    assert (config.lidar.beams, config.lidar.fov_deg, config.lidar.range_noise_m) == (30, 180.0, 0.0)
    with pytest.raises(SensorConfigError, match="LADAR flags: beams"):
        sensor_config_from_arguments(flags("--beams", "0"))
    with pytest.raises(SensorConfigError, match="cannot read"):
        sensor_config_from_arguments(flags("--sensor-config", str(tmp_path / "none.json")))
    with pytest.raises(ConfusionError, match="cannot read"):
        sensor_config_from_arguments(flags("--confusion", str(tmp_path / "none.json")))
