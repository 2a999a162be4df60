"""Validated cloth parameters: bad values stop before any simulation starts."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

KNOWN_CLOTHS = ("train", "a", "b", "c", "d")
# Physics randomised for training data (never for the evaluation cloths a-d).
RANDOMISED_FIELDS = ("width", "height", "mass", "young", "thickness", "damping", "friction")


class ConfigError(ValueError):
    """A configuration value is missing or out of range."""


@dataclass(frozen=True)
class ClothParams:
    name: str
    width: float
    height: float
    grid: tuple[int, int]
    mass: float
    young: float
    poisson: float
    thickness: float
    damping: float
    friction: float
    radius: float

    @property
    def spacing(self) -> tuple[float, float]:
        return self.width / (self.grid[0] - 1), self.height / (self.grid[1] - 1)

    @property
    def nvert(self) -> int:
        return self.grid[0] * self.grid[1]

    def scaled(self, factors: Mapping[str, float]) -> "ClothParams":
        return dataclasses.replace(self, **{k: getattr(self, k) * f for k, f in factors.items()})

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["grid"] = list(self.grid)
        return d


def _num(cfg: Mapping[str, Any], key: str, where: str) -> float:
    if key not in cfg or cfg[key] is None:
        raise ConfigError(f"{where}.{key} is missing")
    try:
        return float(cfg[key])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{key} must be a number, got {cfg[key]!r}") from None


def cloth_params(cfg: Mapping[str, Any], where: str = "cloth") -> ClothParams:
    """Build and check a ClothParams from a cloth config group (cloth/*.yaml)."""
    name = str(cfg.get("name", ""))
    if name not in KNOWN_CLOTHS:
        raise ConfigError(f"{where}.name={name!r} is not a known cloth; expected one of {KNOWN_CLOTHS}")
    vals = {k: _num(cfg, k, where) for k in
            ("width", "height", "mass", "young", "poisson", "thickness", "damping", "friction", "radius")}
    for k in ("width", "height", "mass", "young", "thickness", "radius"):
        if not vals[k] > 0:
            raise ConfigError(f"{where}.{k} must be > 0, got {vals[k]}")
    for k in ("damping", "friction"):
        if vals[k] < 0:
            raise ConfigError(f"{where}.{k} must be >= 0, got {vals[k]}")
    if not 0 <= vals["poisson"] < 0.5:
        raise ConfigError(f"{where}.poisson must be in [0, 0.5), got {vals['poisson']}")
    grid = cfg.get("grid")
    try:
        grid = tuple(int(g) for g in grid)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.grid must be two integers [nx, ny], got {grid!r}") from None
    if len(grid) != 2 or min(grid) < 3:
        raise ConfigError(f"{where}.grid must be two integers >= 3 (vertices per side), got {list(grid)}")
    if vals["thickness"] >= min(vals["width"], vals["height"]):
        raise ConfigError(f"{where}.thickness={vals['thickness']} is not thin beside the cloth's size")
    return ClothParams(name=name, grid=grid, **vals)
