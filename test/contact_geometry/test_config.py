"""contact_geometry.config: strict YAML and the strict dataclass parser behind every configuration file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import pytest

from contact_geometry.config import ConfigError, check_keys, coerce, from_dict, load_yaml, parse_yaml


@dataclass(frozen=True)
class Inner:
    size_m: tuple[float, float] = (0.1, 0.2)
    mode: Literal["fast", "exact"] = "fast"


@dataclass(frozen=True)
class Outer:
    name: str
    rate_hz: float = 10.0
    count: int = 1
    enabled: bool = True
    limit: float | None = None
    inner: Inner = field(default_factory=Inner)
    levels: tuple[Inner, ...] = ()
    tags: dict[str, int] = field(default_factory=dict)
    extra: Any = None
    path: Path | None = None

    def __post_init__(self) -> None:
        if self.count < 0:
            raise ValueError("count must be >= 0")


class MyError(ValueError):
    pass


def test_a_full_mapping_is_converted() -> None:
    cfg = from_dict(Outer, {"name": "a", "rate_hz": 5, "count": 3, "enabled": False, "limit": None,
                            "inner": {"size_m": [1, 2.5], "mode": "exact"}, "levels": [{}, {"mode": "exact"}],
                            "tags": {"x": 1}, "extra": [1, "two"], "path": "/tmp/x"}, "f.yaml")
    assert cfg == Outer("a", 5.0, 3, False, None, Inner((1.0, 2.5), "exact"), (Inner(), Inner(mode="exact")),
                        {"x": 1}, [1, "two"], Path("/tmp/x"))
    assert isinstance(cfg.rate_hz, float) and isinstance(cfg.inner.size_m, tuple)
    assert from_dict(Outer, {"name": "b", "rate_hz": "1/240"}, "f").rate_hz == pytest.approx(1 / 240)
    assert from_dict(Outer, None, "f", given={"name": "c"}) == Outer("c")


@pytest.mark.parametrize("data, message", [
    ({"name": "a", "rate_hs": 1.0}, r"f.yaml: unknown key 'rate_hs' \(did you mean 'rate_hz'\?\); allowed: name, "),
    ({"name": "a", True: 1}, r"f.yaml: unknown key True \(a key that is not a string: quote it\)"),
    ({}, r"f.yaml: missing key 'name'"),
    ({"name": 3}, r"f.yaml.name: must be a string, got 3"),
    ({"name": "a", "count": 1.5}, r"f.yaml.count: must be an integer, got 1.5"),
    ({"name": "a", "count": True}, r"f.yaml.count: must be an integer, got True"),
    ({"name": "a", "enabled": "yes"}, r"f.yaml.enabled: must be true or false"),
    ({"name": "a", "rate_hz": float("nan")}, r"f.yaml.rate_hz: must be a finite number"),
    ({"name": "a", "rate_hz": "1/0"}, r"f.yaml.rate_hz: must be a number"),
    ({"name": "a", "inner": {"mode": "slow"}}, r"f.yaml.inner.mode: must be one of 'fast', 'exact', got 'slow'"),
    ({"name": "a", "inner": {"size_m": [1.0]}}, r"f.yaml.inner.size_m: must be a list of 2 values, got 1"),
    ({"name": "a", "inner": {"size_m": [1.0, "x"]}}, r"f.yaml.inner.size_m\[1\]: must be a finite number"),
    ({"name": "a", "levels": [{}, {"sise_m": 1}]}, r"f.yaml.levels\[1\]: unknown key 'sise_m' \(did you mean"),
    ({"name": "a", "inner": []}, r"f.yaml.inner: must be a mapping, got list"),
    ({"name": "a", "tags": {"x": "1"}}, r"f.yaml.tags.x: must be an integer"),
    ({"name": "a", "count": -1}, r"f.yaml: count must be >= 0"),  # the dataclass's own check, with the place
])
def test_mistakes_name_the_file_and_key(data: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_dict(Outer, data, "f.yaml")


def test_the_error_class_is_the_callers() -> None:
    with pytest.raises(MyError, match="g: unknown key 'x'"):
        from_dict(Inner, {"x": 1}, "g", error=MyError)
    with pytest.raises(MyError, match=r"g\.size_m: must be a list"):
        from_dict(Inner, {"size_m": 3}, "g", error=MyError)
    with pytest.raises(MyError, match="h: unknown key 'b'"):
        check_keys({"a": 1, "b": 2}, ["a"], "h", error=MyError)
    assert coerce([1, 2], tuple[int, ...], "v") == (1, 2)
    with pytest.raises(TypeError, match="unsupported field type"):
        coerce(1, set[int], "v")  # a bug in a dataclass, not a user's mistake


def test_yaml_is_strict_and_errors_name_the_file(tmp_path) -> None:
    assert parse_yaml("a: 1\nb: [x, 2]\n") == {"a": 1, "b": ["x", 2]}
    path = tmp_path / "c.yaml"
    path.write_text("a: 1\nb: {c: 2, c: 3}\n")
    with pytest.raises(ConfigError, match=rf"{path}: not a valid YAML robot file: .*duplicate key 'c'"):
        load_yaml(path, "robot file")
    path.write_text("a: [1\n")
    with pytest.raises(MyError, match=rf"{path}: not a valid YAML"):
        load_yaml(path, error=MyError)
    with pytest.raises(ConfigError, match=rf"{tmp_path / 'none.yaml'}: no such scene file"):
        load_yaml(tmp_path / "none.yaml", "scene file")
    with pytest.raises(KeyError):
        load_yaml(tmp_path / "none.yaml", missing=KeyError)
    path.write_text("!!python/object:os.system {}\n")  # safe: no arbitrary objects
    with pytest.raises(ConfigError, match="not a valid YAML"):
        load_yaml(path)
