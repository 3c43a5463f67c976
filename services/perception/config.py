"""Sensor settings: defaults, a ``tbsnav.sensor/1`` JSON file, and the flags that override them."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from common.errors import UserError
from services.perception.classifier import Classifier, load_classifier, parse_confusion
from services.perception.clustering import ClusterConfig
from services.perception.lidar import LidarConfig
from services.perception.tracking import TrackConfig

__all__ = [
    "SENSOR_FORMAT",
    "SensorConfig",
    "SensorConfigError",
    "default_sensor_config_path",
    "load_sensor_config",
    "parse_sensor_config",
    "sensor_config_from_arguments",
]

SENSOR_FORMAT = "tbsnav.sensor/1"
"""The value of a sensor configuration file's ``format`` field."""

_SECTIONS: dict[str, type] = {"lidar": LidarConfig, "clustering": ClusterConfig, "tracking": TrackConfig}


class SensorConfigError(UserError):
    """Sensor settings that cannot be used; the message names the file or flag and the field."""


@dataclass(frozen=True)
class SensorConfig:
    """Everything simulated sensing needs: the LADAR, clustering, tracking and the classifier.

    ``classifier`` ``None`` means the shipped default confusion.
    """

    lidar: LidarConfig = field(default_factory=LidarConfig)
    clustering: ClusterConfig = field(default_factory=ClusterConfig)
    tracking: TrackConfig = field(default_factory=TrackConfig)
    classifier: Classifier | None = None


def _typed(value: Any, default: Any, where: str) -> Any:
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SensorConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SensorConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _section(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise SensorConfigError(f"{where}: expected an object of settings")
    defaults = cls()
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise SensorConfigError(
            f"{where}.{unknown[0]}: unknown setting (allowed: {', '.join(sorted(names))})"
        )
    values = {name: _typed(value, getattr(defaults, name), f"{where}.{name}") for name, value in data.items()}
    try:
        return cls(**values)
    except ValueError as error:
        raise SensorConfigError(f"{where}: {error}") from None


def parse_sensor_config(data: Any, source: str | None = None, base: Path | None = None) -> SensorConfig:
    """Validate a decoded sensor document; a ``confusion`` path is relative to ``base``.

    Raises :class:`SensorConfigError` (or, for the confusion it names or holds,
    :class:`~services.perception.classifier.ConfusionError`) with the field's place.
    """
    prefix = f"{source}: " if source else ""
    if not isinstance(data, dict):
        raise SensorConfigError(f"{prefix}expected a JSON object at the top level")
    if data.get("format") != SENSOR_FORMAT:
        raise SensorConfigError(f"{prefix}format: expected {SENSOR_FORMAT!r}, got {data.get('format')!r}")
    allowed = {"format", "description", "confusion", *_SECTIONS}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise SensorConfigError(
            f"{prefix}{unknown[0]}: unknown field (allowed: {', '.join(sorted(allowed))})"
        )
    sections = {
        name: _section(cls, data[name], f"{prefix}{name}") for name, cls in _SECTIONS.items() if name in data
    }
    classifier = None
    confusion = data.get("confusion")
    if isinstance(confusion, str):
        classifier = load_classifier((base or Path.cwd()) / confusion)
    elif isinstance(confusion, dict):
        classifier = parse_confusion(confusion, f"{source}: confusion" if source else "confusion")
    elif confusion is not None:
        raise SensorConfigError(f"{prefix}confusion: expected a file name or a tbsnav.confusion/1 object")
    return SensorConfig(**sections, classifier=classifier)


def default_sensor_config_path() -> Path:
    """The shipped sensor file: every default setting spelled out, a starting point for your own."""
    return Path(str(resources.files("services.perception") / "data" / "sensor.json"))


def load_sensor_config(path: str | Path) -> SensorConfig:
    """Read a sensor configuration file; raises :class:`SensorConfigError` naming the file and field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise SensorConfigError(f"{path}: cannot read: {error.strerror or error}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise SensorConfigError(f"{path}: not valid JSON: {error}") from None
    return parse_sensor_config(data, str(path), path.parent)


_LIDAR_FLAGS = {
    "beams": "beams",
    "fov": "fov_deg",
    "max_range": "max_range_m",
    "range_noise": "range_noise_m",
}


def sensor_config_from_arguments(args: argparse.Namespace) -> SensorConfig:
    """The settings of the flags of :func:`add_sensor_arguments`: the file (or defaults), then each flag."""
    config = load_sensor_config(args.sensor_config) if args.sensor_config else SensorConfig()
    overrides = {
        setting: getattr(args, flag)
        for flag, setting in _LIDAR_FLAGS.items()
        if getattr(args, flag) is not None
    }
    if overrides:
        try:
            config = dataclasses.replace(config, lidar=dataclasses.replace(config.lidar, **overrides))
        except ValueError as error:
            raise SensorConfigError(f"LADAR flags: {error}") from None
    if args.confusion:
        config = dataclasses.replace(config, classifier=load_classifier(args.confusion))
    return config
