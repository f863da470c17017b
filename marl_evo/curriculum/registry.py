"""Curricula by name, and curriculum TOML files.

A curriculum file holds ``name`` (a registered curriculum), ``ranges`` (the ranges TOML, relative to
the file; default ``../envs/paper_training.toml``, else the installed paper ranges) and the options
of that curriculum as top-level keys. Options that name files (``ranking``) are read relative to
the curriculum file. Everything is checked on loading: an unknown key or name, a value out of range,
a variable not in the ranges file, a missing file or a ranking for other variables raises a
ValueError naming the file and the field, before any training starts.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from marl_evo.config import VariableRanges, default_ranges_path, load_toml
from marl_evo.curriculum.base import Curriculum
from marl_evo.registry import Registry

__all__ = [
    "CurriculumConfig",
    "curriculum_names",
    "load_curriculum",
    "make_curriculum",
    "register_curriculum",
]

_REGISTRY: Registry[type[Curriculum]] = Registry("curriculum", set_name=True)
DEFAULT_RANGES = "../envs/paper_training.toml"


def register_curriculum(name: str) -> Callable[[type[Curriculum]], type[Curriculum]]:
    """Class decorator: make a `Curriculum` subclass available as ``name = "NAME"`` in curriculum files."""

    return _REGISTRY.register(name)


def curriculum_names() -> list[str]:
    _load_builtins()
    return sorted(_REGISTRY.names())


BUILTIN_MODULES = ("simple", "ect", "population", "learnability")


def _load_builtins() -> None:
    """Import the modules of the shipped curricula (each registers itself)."""
    import importlib

    for module in BUILTIN_MODULES:
        importlib.import_module(f"marl_evo.curriculum.{module}")


def curriculum_class(name: Any) -> type[Curriculum]:
    _load_builtins()
    if name not in _REGISTRY:
        raise ValueError(f"name = {name!r}: unknown curriculum; expected one of {sorted(_REGISTRY.names())}")
    return _REGISTRY.get(name)


@dataclass(frozen=True)
class CurriculumConfig:
    """A parsed curriculum file: its name, its options (the curriculum's frozen dataclass) and ranges."""

    name: str
    options: Any
    ranges: VariableRanges
    ranges_path: str
    path: str | None = None


def options_from_mapping(cls: type[Curriculum], data: Mapping[str, Any], base: Path | None) -> Any:
    """The curriculum's options from a table; file options resolved against ``base``."""
    allowed = [f.name for f in fields(cls.Options)]
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ValueError(f"{cls.name}: unknown key(s) {unknown}; allowed keys: {['name', 'ranges', *allowed]}")
    values = dict(data)
    for key in getattr(cls.Options, "FILE_FIELDS", ()):
        value = values.get(key)
        if isinstance(value, str) and value not in getattr(cls.Options, "FILE_WORDS", ()) and base is not None:
            path = Path(value).expanduser()
            values[key] = str(path if path.is_absolute() else (base / path).resolve())
    return cls.Options(**values)


def parse_curriculum(data: Mapping[str, Any], base: Path | None = None, source: str = "curriculum") -> CurriculumConfig:
    """A `CurriculumConfig` from a table (``base``: the folder relative paths start from)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: expected a table, got {type(data).__name__}")  # noqa: TRY004
    data = dict(data)
    if "name" not in data:
        raise ValueError(f"{source}: missing key 'name'; expected one of {curriculum_names()}")
    cls = curriculum_class(data.pop("name"))
    ranges_value = data.pop("ranges", None)
    if ranges_value is None:
        candidate = (base / DEFAULT_RANGES).resolve() if base is not None else None
        ranges_path = candidate if candidate is not None and candidate.is_file() else default_ranges_path()
    else:
        if not isinstance(ranges_value, str):
            raise ValueError(f"{source}: ranges = {ranges_value!r}: expected the path of a ranges TOML")
        p = Path(ranges_value).expanduser()
        ranges_path = p if p.is_absolute() or base is None else (base / p).resolve()
        if not ranges_path.is_file():
            raise ValueError(f"{source}: ranges = {ranges_value!r}: file not found ({ranges_path})")
    ranges = VariableRanges.from_toml(ranges_path)
    options = options_from_mapping(cls, data, base)
    config = CurriculumConfig(cls.name, options, ranges, str(ranges_path), source)
    cls(options, ranges, 0)  # the curriculum's own checks (ranking file, level order) before training
    return config


def load_curriculum(path: str | Path) -> CurriculumConfig:
    """Parse and check a curriculum TOML file; errors name the file and the field."""
    path = Path(path)
    data = load_toml(path)
    try:
        return parse_curriculum(data, path.resolve().parent, str(path))
    except ValueError as exc:
        text = str(exc)
        raise ValueError(text if text.startswith(str(path)) else f"{path}: {text}") from None


def make_curriculum(
    config: CurriculumConfig | str | Path | Mapping[str, Any],
    seed: int | np.random.SeedSequence = 0,
    *,
    ranker: Callable[..., Any] | None = None,
) -> Curriculum:
    """A fresh curriculum from a parsed config, a curriculum file, or a table; its generator is seeded
    with ``seed`` (the run seed, or a child SeedSequence of it). ``ranker`` replaces the built-in
    ranking measurement (see `marl_evo.curriculum.ranking`)."""
    if isinstance(config, (str, Path)):
        config = load_curriculum(config)
    elif isinstance(config, Mapping):
        config = parse_curriculum(config)
    cls = curriculum_class(config.name)
    return cls(config.options, config.ranges, seed, ranker=ranker)
