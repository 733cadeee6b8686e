"""Strict reading of TOML config files: unknown keys, missing fields and bad values name the field."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from spacecrawl import config_dir
from spacecrawl.errors import ConfigError


_SINGULAR = {"robots": "robot", "scenarios": "scenario", "training": "training"}


def resolve_config(name_or_path: str | Path, kind: str) -> Path:
    """A built-in config by name (e.g. 'reference' in robots/) or a user's file path."""
    what = _SINGULAR.get(kind, kind)
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or len(p.parts) > 1:
        if not p.is_file():
            raise ConfigError(f"{what} config file not found: {p}")
        return p
    builtin = config_dir() / kind / f"{p.name}.toml"
    if not builtin.is_file():
        names = sorted(q.stem for q in (config_dir() / kind).glob("*.toml"))
        raise ConfigError(f"unknown {what} config '{p}' (built-in: {', '.join(names)}; or give a .toml path)")
    return builtin


def load_toml(path: Path, kind: str | None = None, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A config file's tables. `extends = "NAME or PATH"` at its top makes it an override of that
    config: its tables merge into the parent's key by key, anything else it sets replaces the
    parent's. NAME is a built-in config of `kind`; a PATH is relative to this file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: malformed TOML: {e}") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str) or not parent:
        raise ConfigError(f"{path}: field 'extends' must be a config name or a .toml path (got {parent!r})")
    p = Path(parent)
    if p.suffix == ".toml" or len(p.parts) > 1:
        parent_path = p if p.is_absolute() else path.parent / p
        if not parent_path.is_file():
            raise ConfigError(f"{path}: field 'extends': no config file {parent_path}")
    elif kind is None:
        raise ConfigError(f"{path}: field 'extends' must be a .toml path here (got {parent!r})")
    else:
        parent_path = resolve_config(parent, kind)
    chain = _chain + (path.resolve(),)
    if parent_path.resolve() in chain:
        raise ConfigError(f"{path}: field 'extends' loops back to {parent_path}")
    return merge_tables(load_toml(parent_path, kind, chain), data)


def merge_tables(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """`override` laid over `base`: tables merge recursively, every other value replaces."""
    out = dict(base)
    for k, v in override.items():
        out[k] = merge_tables(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


class Section:
    """A view of one table of a config that records which keys were read.

    `done()` rejects keys nobody asked for, so a misspelled key is an error, not a silent default.
    """

    def __init__(self, data: Any, where: str, source: str):
        self.where, self.source = where, source
        if not isinstance(data, dict):
            self.fail(where, "must be a table")
        self.data = data
        self.used: set[str] = set()

    def fail(self, field: str, why: str) -> None:
        raise ConfigError(f"{self.source}: field '{field}' {why}")

    def _path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ..., ) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail(self._path(key), "is missing")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False) -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(self._path(key), f"must be a finite number (got {v!r})")
        if positive and v <= 0:
            self.fail(self._path(key), f"must be > 0 (got {v})")
        if nonneg and v < 0:
            self.fail(self._path(key), f"must be >= 0 (got {v})")
        return float(v)

    def integer(self, key: str, default: Any = ..., *, minimum: int | None = None) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(self._path(key), f"must be an integer (got {v!r})")
        if minimum is not None and v < minimum:
            self.fail(self._path(key), f"must be >= {minimum} (got {v})")
        return int(v)

    def boolean(self, key: str, default: Any = ...) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            self.fail(self._path(key), f"must be true or false (got {v!r})")
        return v

    def string(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            self.fail(self._path(key), f"must be a string (got {v!r})")
        if choices and v not in choices:
            self.fail(self._path(key), f"must be one of {', '.join(choices)} (got {v!r})")
        return v

    def vector(self, key: str, n: int | None = None, default: Any = ..., *, positive: bool = False,
               nonneg: bool = False) -> tuple[float, ...]:
        v = self.raw(key, default)
        ok = isinstance(v, (list, tuple)) and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        if not ok or (n is not None and len(v) != n):
            size = f"{n} " if n is not None else ""
            self.fail(self._path(key), f"must be a list of {size}finite numbers (got {v!r})")
        if positive and any(x <= 0 for x in v):
            self.fail(self._path(key), f"must be all > 0 (got {v})")
        if nonneg and any(x < 0 for x in v):
            self.fail(self._path(key), f"must be all >= 0 (got {v})")
        return tuple(float(x) for x in v)

    def section(self, key: str, default: Any = ...) -> "Section":
        v = self.raw(key, {} if default is not ... else default)
        return Section(v, self._path(key), self.source)

    def sections(self, key: str) -> list["Section"]:
        v = self.raw(key)
        if not isinstance(v, list) or not v:
            self.fail(self._path(key), "must be a non-empty list of tables")
        return [Section(x, f"{self._path(key)}[{i}]", self.source) for i, x in enumerate(v)]

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            self.fail(self._path(extra[0]), "is not a known key")
