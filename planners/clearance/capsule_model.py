"""Capsule hulls of robots and obstacles: the model files beside the URDFs and a setup's obstacles.

Every body is a union of capsules (a segment plus a radius [m]). A
:class:`CapsuleModel` holds a robot's capsules in its link frames (read from a
model file by :func:`load_capsules`; the built-in ones beside the URDFs by
:func:`capsules_for`); :class:`Obstacles` are static capsules in the world frame
from a setup's ``[[plan.obstacles]]`` (:func:`parse_obstacles`).
:mod:`optcal.planners.clearance.capsule_clearance` places them and measures the distances.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError, OptcalError, SetupError
from optcal.files.toml_values import check_keys
from optcal.kinematics.chain import Chain, load_registered_chain
from optcal.models import MODELS

__all__ = ["CapsuleModel", "Obstacles", "capsules_for", "load_capsules", "parse_obstacles"]

_CAPSULE_KEYS = ("a_m", "b_m", "link", "radius_m")


_OBSTACLE_KEYS = ("a_m", "b_m", "name", "radius_m")


def _check_capsule_arrays(
    names: Sequence[str],
    a_m: npt.ArrayLike,
    b_m: npt.ArrayLike,
    radius_m: npt.ArrayLike,
    what: str,
    error: type[Exception],
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    names = tuple(names)
    a = np.array(a_m, dtype=float)
    b = np.array(b_m, dtype=float)
    r = np.array(radius_m, dtype=float)
    k = len(names)
    if a.shape != (k, 3) or b.shape != (k, 3) or r.shape != (k,):
        raise error(
            f"{what}: a_m and b_m must be ({k}, 3) and radius_m ({k},) for {k} capsules, "
            f"got {a.shape}, {b.shape}, {r.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise error(f"{what}: capsule end points must be finite")
    if np.any(~np.isfinite(r) | (r <= 0)):
        raise error(f"{what}: radius_m must be finite and > 0, got {r.tolist()}")
    return names, a, b, r


@dataclass(frozen=True, eq=False)
class CapsuleModel:
    """Capsule hulls of a chain's links, each in its link's frame.

    Attributes:
        links: (K,) link name of each capsule (one of the chain's ``link_names``;
            a link may carry several capsules).
        a_m, b_m: (K, 3) segment end points in the link frame [m].
        radius_m: (K,) capsule radii [m].
    """

    links: tuple[str, ...]
    a_m: np.ndarray
    b_m: np.ndarray
    radius_m: np.ndarray

    def __post_init__(self) -> None:
        names, a, b, r = _check_capsule_arrays(
            self.links, self.a_m, self.b_m, self.radius_m, "CapsuleModel", ModelError
        )
        for field_name, value in (("links", names), ("a_m", a), ("b_m", b), ("radius_m", r)):
            object.__setattr__(self, field_name, value)

    def __len__(self) -> int:
        return len(self.links)

    @property
    def segments_m(self) -> np.ndarray:
        """(K, 2, 3) end points ``[a, b]`` in the link frames [m]."""
        return np.stack([self.a_m, self.b_m], axis=1)

    def indices_of(self, link: str) -> np.ndarray:
        """Indices (into the K capsules) of the capsules on ``link``, for ``exclude`` pairs."""
        if link not in self.links:
            raise ModelError(
                f"no capsule on link '{link}'; links with capsules: {', '.join(dict.fromkeys(self.links))}"
            )
        return np.flatnonzero(np.array(self.links) == link)


@dataclass(frozen=True, eq=False)
class Obstacles:
    """Static capsules in the world frame (a setup's ``[[plan.obstacles]]``).

    Attributes:
        names: (L,) obstacle names.
        a_m, b_m: (L, 3) segment end points in the world frame [m].
        radius_m: (L,) radii [m].
    """

    names: tuple[str, ...]
    a_m: np.ndarray
    b_m: np.ndarray
    radius_m: np.ndarray

    def __post_init__(self) -> None:
        names, a, b, r = _check_capsule_arrays(
            self.names, self.a_m, self.b_m, self.radius_m, "Obstacles", SetupError
        )
        for field_name, value in (("names", names), ("a_m", a), ("b_m", b), ("radius_m", r)):
            object.__setattr__(self, field_name, value)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def segments_m(self) -> np.ndarray:
        """(L, 2, 3) end points ``[a, b]`` in the world frame [m], the static ``B`` of :func:`min_clearance`."""
        return np.stack([self.a_m, self.b_m], axis=1)


def _vector3(value: object, what: str, error: type[Exception]) -> np.ndarray:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise error(f"{what} must be a list of 3 numbers [m], got {value!r}")
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in value):
        raise error(f"{what} must be a list of 3 numbers [m], got {value!r}")
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise error(f"{what} must be finite numbers [m], got {value!r}")
    return arr


def _radius(value: object, what: str, error: type[Exception]) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"{what} must be a number [m], got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise error(f"{what} must be a finite number > 0 [m], got {value!r}")
    return float(value)


def _check_table_keys(
    table: Mapping[str, Any], valid: tuple[str, ...], where: str, path: str, error: type[OptcalError]
) -> None:
    """Strict keys (:func:`~optcal.files.toml_values.check_keys`), and every one of ``valid`` given."""
    check_keys(where, table, valid, path, error)
    missing = [key for key in valid if key not in table]
    if missing:
        raise error(f"{path}: {where}: missing key(s) {', '.join(missing)}")


def _parse_capsules(raw: Mapping[str, Any], where: str, chain: Chain) -> CapsuleModel:
    check_keys("", raw, ("capsule",), where, ModelError)
    tables = raw.get("capsule")
    if not isinstance(tables, list) or not tables:
        raise ModelError(f"{where}: needs at least one [[capsule]] table (link, a_m, b_m, radius_m)")
    links, a, b, r = [], [], [], []
    for i, table in enumerate(tables, start=1):
        what = f"{where}: [[capsule]] #{i}"
        _check_table_keys(table, _CAPSULE_KEYS, f"[[capsule]] #{i}", where, ModelError)
        link = table["link"]
        if link not in chain.link_names:
            raise ModelError(
                f"{what}: link {link!r} is not a link of chain {chain.name}; "
                f"links: {', '.join(chain.link_names)}"
            )
        links.append(link)
        a.append(_vector3(table["a_m"], f"{what} a_m", ModelError))
        b.append(_vector3(table["b_m"], f"{what} b_m", ModelError))
        r.append(_radius(table["radius_m"], f"{what} radius_m", ModelError))
    return CapsuleModel(tuple(links), np.array(a), np.array(b), np.array(r))


def _parse_toml(text: str, where: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"{where}: not valid TOML ({err})") from None


def load_capsules(path: str | Path, chain: Chain) -> CapsuleModel:
    """Read a capsule file (TOML ``[[capsule]]`` tables: link, a_m, b_m, radius_m) for ``chain``.

    Strict: unknown or missing keys, a link that is not one of
    ``chain.link_names``, or a radius <= 0 raise :class:`~optcal.errors.ModelError`.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(f"capsule file not found: {p}") from None
    except OSError as err:
        raise ModelError(f"cannot read capsule file {p}: {err.strerror}") from None
    return _parse_capsules(_parse_toml(text, str(p)), str(p), chain)


_BUILT_IN: dict[str, CapsuleModel | None] = {}


def capsules_for(chain_name: str) -> CapsuleModel | None:
    """The built-in capsule model of a registered chain (``"ar601m-leg"``, ``"iiwa14"``).

    The file is ``<urdf stem>.capsules.toml`` beside the model's URDF in
    ``optcal/models``. Returns None for a name that is not a built-in model
    (a user's URDF chain) or a model without a capsule file. Read once per name (a session check
    asks for it on every setup it holds: the file's parse and its chain cost milliseconds each time);
    the model's arrays are read-only.
    """
    if chain_name not in _BUILT_IN:
        model = _read_built_in(chain_name)
        if model is not None:
            for array in (model.a_m, model.b_m, model.radius_m):
                array.setflags(write=False)
        _BUILT_IN[chain_name] = model
    return _BUILT_IN[chain_name]


def _read_built_in(chain_name: str) -> CapsuleModel | None:
    entry = MODELS.get(chain_name)
    if entry is None:
        return None
    name = f"{Path(entry.urdf_file).stem}.capsules.toml"
    resource = resources.files("optcal.models").joinpath(name)
    if not resource.is_file():
        return None
    raw = _parse_toml(resource.read_text(encoding="utf-8"), name)
    return _parse_capsules(raw, name, load_registered_chain(chain_name))


def parse_obstacles(obstacles: object, path: str = "<string>") -> Obstacles:
    """Static obstacles from a setup's ``[[plan.obstacles]]`` list of tables.

    Each table is ``{ name = "trunk", a_m = [x, y, z], b_m = [x, y, z], radius_m = 0.15 }``
    in the world frame (the measuring arm's base) [m]; every key is required
    and names are unique. Bad input raises :class:`~optcal.errors.SetupError`
    naming ``path`` and the obstacle. An empty list gives no obstacles.
    """
    if not isinstance(obstacles, list | tuple):
        raise SetupError(
            f"{path}: plan.obstacles must be an array of tables ([[plan.obstacles]]), got {obstacles!r}"
        )
    names: list[str] = []
    a: list[np.ndarray] = []
    b: list[np.ndarray] = []
    r: list[float] = []
    for i, table in enumerate(obstacles, start=1):
        label = table.get("name") if isinstance(table, dict) else None
        which = f"[[plan.obstacles]] #{i}" + (f" ({label!r})" if isinstance(label, str) else "")
        what = f"{path}: {which}"
        _check_table_keys(table, _OBSTACLE_KEYS, which, path, SetupError)
        name = table["name"]
        if not isinstance(name, str) or not name:
            raise SetupError(f"{what}: name must be a non-empty string, got {name!r}")
        if name in names:
            raise SetupError(f"{what}: name {name!r} is already used by obstacle #{names.index(name) + 1}")
        names.append(name)
        a.append(_vector3(table["a_m"], f"{what} a_m", SetupError))
        b.append(_vector3(table["b_m"], f"{what} b_m", SetupError))
        r.append(_radius(table["radius_m"], f"{what} radius_m", SetupError))
    return Obstacles(tuple(names), np.reshape(a, (-1, 3)), np.reshape(b, (-1, 3)), np.array(r, dtype=float))
