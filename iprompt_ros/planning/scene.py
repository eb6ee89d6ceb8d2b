"""Scenes: strawberries hanging on stems from a table top, as data.

A scene file (YAML) holds ``frame_id``, ``table_top_z`` and ``fruits``; each fruit has ``id``,
``ripe``, ``position [x, y, z]`` (the fruit centre) and ``stem_root [x, y, z]`` (where its stem
meets the table-top plane z = z_tt), and optionally ``stiffness`` (N m / rad, for the simulation's
hinge). Frames and conventions are those of ``docs/paper-reading.md``: i along the row, j across it
away from the robot, k up.

The stem direction ``u_stem`` of a fruit is the unit vector from the fruit centre to its root, as a
detector reports it (the local +z axis of the fruit's pose).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from iprompt_ros.config.bounded_yaml import YamlLimitError, YamlLimits, load_yaml_file
from iprompt_ros.config.resources import scene_file
from iprompt_ros.errors import SceneError, ShapeError, first_unprintable, printable

#: How far (m) a stem root may sit from the table-top plane and still be "on" it.
ROOT_PLANE_TOLERANCE = 1e-6
#: Coordinates beyond this (m) are refused: no fruit is that far, and squared distances would
#: overflow.
MAX_COORDINATE = 1e4
#: Most fruits a scene file may hold by default (as many as planner_node takes from its
#: detections).
MAX_FRUITS = 5000
#: Bounds on any scene file: a 1 MiB file holds about 8,000 fruits; a scene needs no deep nesting
#: and few aliases (a YAML alias bomb froze the simulation for minutes).
SCENE_FILE_LIMITS = YamlLimits(
    max_bytes=1 << 20, max_depth=16, max_aliases=1000, max_nodes=200_000
)


def scene_file_limits(max_fruits: int) -> YamlLimits:
    """Return the bounds on a scene file of at most ``max_fruits`` fruits.

    They are 512 bytes and 40 YAML nodes a fruit (the bundled files need 130 and 16) plus 16 KiB
    and 1000 nodes of comments and the rest, within :data:`SCENE_FILE_LIMITS`. Reading a file is
    refused before its fruits are counted, and parsing costs about 5 us a byte: a file of 5,000
    fruits held a simulation that takes 200 for 20 s.
    """
    return YamlLimits(
        max_bytes=min(SCENE_FILE_LIMITS.max_bytes, (16 << 10) + 512 * max_fruits),
        max_depth=SCENE_FILE_LIMITS.max_depth,
        max_aliases=SCENE_FILE_LIMITS.max_aliases,
        max_nodes=min(SCENE_FILE_LIMITS.max_nodes, 1000 + 40 * max_fruits),
    )


def checked_name(label: str, text: str) -> str:
    """Return ``text``, a fruit id or a scene's name, frame or kind; SceneError if unprintable.

    Such names are printed in log lines, tables and error messages: one holding a newline, a
    control or a bidi character (what :func:`~iprompt_ros.errors.printable` escapes) could forge a
    line or reorder it, so it is refused here, where every scene is made, and named escaped.
    """
    bad = first_unprintable(text)
    if bad is not None:
        raise SceneError(f"{label} '{printable(text)}' holds {printable(bad)} (U+{ord(bad):04X}): "
                         'ids and names take no control or bidi character')
    return text


@dataclass(frozen=True)
class Fruit:
    """One strawberry: centre ``position (3,)``, ``stem_root (3,)`` on the table top."""

    id: str
    ripe: bool
    position: np.ndarray
    stem_root: np.ndarray
    stiffness: float | None = None

    @property
    def stem_vector(self) -> np.ndarray:
        """Root minus centre, shape (3,)."""
        return self.stem_root - self.position

    @property
    def stem_length(self) -> float:
        """L_stem = |root - fruit| (m)."""
        return float(np.linalg.norm(self.stem_vector))

    @property
    def stem_direction(self) -> np.ndarray:
        """u_stem, unit vector from the fruit centre towards its root, shape (3,)."""
        return self.stem_vector / self.stem_length


def _as_points(name: str, value: Any, n: int | None = None) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SceneError(f'{name} must be numbers, got {value!r}') from exc
    if array.ndim != 2 or array.shape[1] != 3 or (n is not None and array.shape[0] != n):
        want = f'({n}, 3)' if n is not None else '(n, 3)'
        raise ShapeError(f'{name} must have shape {want}, got {array.shape}')
    return array


def stem_root_on_table(position: np.ndarray, stem_direction: np.ndarray, table_top_z: float,
                       ids: Sequence[str] | None = None) -> np.ndarray:
    """Where each stem line meets the table-top plane (Algorithm 1, step 9).

    Parameters
    ----------
    position : array, shape (n, 3)
        Fruit centres.
    stem_direction : array, shape (n, 3)
        u_stem of each fruit (need not be unit length, must not be zero).
    table_top_z : float
        z_tt, height of the table-top plane.

    Returns
    -------
    roots : array, shape (n, 3)

    Raises
    ------
    SceneError
        A direction is zero, or its stem points down or runs parallel to the table, so that it
        never reaches the table top above the fruit; or a fruit is not below the table top.
    """
    position = _as_points('position', position)
    direction = _as_points('stem_direction', stem_direction, len(position))
    names = list(ids) if ids is not None else [str(i) for i in range(len(position))]
    norm = np.linalg.norm(direction, axis=1)
    rise = table_top_z - position[:, 2]
    bad = np.flatnonzero(~(norm > 1e-12) | ~(direction[:, 2] > 1e-9 * norm) | ~(rise > 0))
    if bad.size:
        i = int(bad[0])
        raise SceneError(f'fruit {names[i]}: stem direction {direction[i].tolist()} from '
                         f'{position[i].tolist()} does not reach the table top z = {table_top_z}')
    return position + direction * (rise / direction[:, 2])[:, None]


@dataclass(frozen=True, eq=False)
class Scene:
    """Fruits of one scene, held as arrays so that scenes of 10,000 fruits stay cheap.

    Attributes
    ----------
    ids : tuple of str, length n
    ripe : array of bool, shape (n,)
    positions : array, shape (n, 3)
        Fruit centres.
    stem_roots : array, shape (n, 3)
        Stem roots, on the plane z = table_top_z.
    stiffness : array, shape (n,)
        Hinge stiffness per stem, NaN where the scene leaves it to the simulation's default.
    sigmas : array, shape (n,)
        How unsure each centre is: the largest standard deviation of its estimate (m); 0 for a
        scene that is the truth (a scene file, the simulation's), set from the tracker's
        covariances for a scene of detections (``Detections.to_scene``).
    """

    ids: tuple[str, ...]
    ripe: np.ndarray
    positions: np.ndarray
    stem_roots: np.ndarray
    table_top_z: float
    frame_id: str = 'arm_base'
    stiffness: np.ndarray = field(default=None)  # type: ignore[assignment]
    name: str = ''
    description: str = ''
    kind: str = ''
    sigmas: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        ids = tuple(str(i) for i in self.ids)
        checked_name('scene name', self.name)
        where = f'scene {self.name}: ' if self.name else ''
        checked_name(f'{where}frame_id', self.frame_id)
        checked_name(f'{where}kind', self.kind)
        for fruit_id in ids:
            checked_name(f'{where}fruit id', fruit_id)
        n = len(ids)
        if n == 0:
            raise SceneError(f'scene {self.name or "(unnamed)"} has no fruits')
        positions = _as_points('positions', self.positions, n)
        roots = _as_points('stem_roots', self.stem_roots, n)
        ripe = np.asarray(self.ripe, dtype=bool).reshape(-1)
        if ripe.shape != (n,):
            raise ShapeError(f'ripe must have shape ({n},), got {ripe.shape}')
        stiffness = (np.full(n, np.nan) if self.stiffness is None
                     else np.asarray(self.stiffness, dtype=float).reshape(-1))
        if stiffness.shape != (n,):
            raise ShapeError(f'stiffness must have shape ({n},), got {stiffness.shape}')
        sigmas = (np.zeros(n) if self.sigmas is None
                  else np.asarray(self.sigmas, dtype=float).reshape(-1))
        if sigmas.shape != (n,):
            raise ShapeError(f'sigmas must have shape ({n},), got {sigmas.shape}')
        if not np.all((sigmas >= 0.0) & np.isfinite(sigmas)):
            raise SceneError('sigmas must be finite and >= 0')
        if not (math.isfinite(self.table_top_z) and abs(self.table_top_z) <= MAX_COORDINATE):
            raise SceneError(
                f'table_top_z = {self.table_top_z} is not a finite height within '
                f'{MAX_COORDINATE:g} m'
            )
        if len(set(ids)) != n:
            seen: set[str] = set()
            duplicate = next(i for i in ids if i in seen or seen.add(i))
            raise SceneError(f'fruit id {duplicate} appears more than once')
        for label, array in (('position', positions), ('stem_root', roots)):
            bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
            if bad.size:
                i = int(bad[0])
                raise SceneError(f'fruit {ids[i]}: {label} {array[i].tolist()} is not finite')
            bad = np.flatnonzero(np.abs(array).max(axis=1) > MAX_COORDINATE)
            if bad.size:
                i = int(bad[0])
                raise SceneError(
                    f'fruit {ids[i]}: {label} {array[i].tolist()} is beyond {MAX_COORDINATE:g} m'
                )
        bad = np.flatnonzero(np.abs(roots[:, 2] - self.table_top_z) > ROOT_PLANE_TOLERANCE)
        if bad.size:
            i = int(bad[0])
            raise SceneError(
                f'fruit {ids[i]}: stem root z = {roots[i, 2]} does not reach the table top '
                f'z = {self.table_top_z}'
            )
        bad = np.flatnonzero(~(positions[:, 2] < self.table_top_z))
        if bad.size:
            i = int(bad[0])
            raise SceneError(
                f'fruit {ids[i]}: centre z = {positions[i, 2]} is not below the table top '
                f'z = {self.table_top_z}'
            )
        bad = np.flatnonzero(~(stiffness > 0) & ~np.isnan(stiffness))
        if bad.size:
            i = int(bad[0])
            raise SceneError(f'fruit {ids[i]}: stiffness {stiffness[i]} must be positive')
        for name, value in (('ids', ids), ('positions', positions), ('stem_roots', roots),
                            ('ripe', ripe), ('stiffness', stiffness), ('sigmas', sigmas)):
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_fruits(cls, fruits: Iterable[Fruit], table_top_z: float, frame_id: str = 'arm_base',
                    name: str = '') -> 'Scene':
        fruits = list(fruits)
        return cls(
            ids=tuple(f.id for f in fruits),
            ripe=np.array([f.ripe for f in fruits], dtype=bool),
            positions=np.array([f.position for f in fruits], dtype=float).reshape(-1, 3),
            stem_roots=np.array([f.stem_root for f in fruits], dtype=float).reshape(-1, 3),
            stiffness=np.array([np.nan if f.stiffness is None else f.stiffness for f in fruits]),
            table_top_z=float(table_top_z),
            frame_id=frame_id,
            name=name,
        )

    @classmethod
    def from_dict(cls, data: Any, name: str = '', max_fruits: int = MAX_FRUITS) -> 'Scene':
        """Build from the mapping a scene file holds, of at most ``max_fruits`` fruits."""
        # refused before any message below prints them
        checked_name('scene name', name)
        if not isinstance(data, dict):
            raise SceneError(
                f'scene {name}: expected a mapping with frame_id, table_top_z and fruits'
            )
        for key in ('table_top_z', 'fruits'):
            if key not in data:
                raise SceneError(f'scene {name}: field {key} is missing')
        try:
            table_top_z = float(data['table_top_z'])
        except (TypeError, ValueError) as exc:
            raise SceneError(f'scene {name}: table_top_z must be a number') from exc
        entries = data['fruits']
        if not isinstance(entries, list):
            raise SceneError(f'scene {name}: fruits must be a list')
        if len(entries) > max_fruits:
            raise SceneError(
                f'scene {name}: {len(entries)} fruits, more than the {max_fruits} allowed'
            )
        fruits = []
        for index, entry in enumerate(entries):
            if not isinstance(entry, dict):
                raise SceneError(f'scene {name}: fruit #{index} is not a mapping')
            fruit_id = checked_name(f'scene {name}: fruit id', str(entry.get('id', f'#{index}')))
            for key in ('id', 'ripe', 'position', 'stem_root'):
                if key not in entry:
                    raise SceneError(f'scene {name}: fruit {fruit_id}: field {key} is missing')
            if not isinstance(entry['ripe'], bool):
                raise SceneError(f'scene {name}: fruit {fruit_id}: ripe must be true or false')
            points = {}
            for key in ('position', 'stem_root'):
                try:
                    points[key] = np.array(entry[key], dtype=float)
                except (TypeError, ValueError) as exc:
                    raise SceneError(
                        f'scene {name}: fruit {fruit_id}: {key} must be 3 numbers'
                    ) from exc
                if points[key].shape != (3,):
                    raise SceneError(
                        f'scene {name}: fruit {fruit_id}: {key} must be 3 numbers, got '
                        f'{entry[key]!r}'
                    )
            stiffness = entry.get('stiffness')
            if stiffness is not None:
                try:
                    stiffness = float(stiffness)
                except (TypeError, ValueError):
                    raise SceneError(
                        f'scene {name}: fruit {fruit_id}: stiffness must be a number, got '
                        f'{stiffness!r}'
                    ) from None
            fruits.append(
                Fruit(fruit_id, entry['ripe'], points['position'], points['stem_root'], stiffness)
            )
        scene = cls.from_fruits(fruits, table_top_z, str(data.get('frame_id', 'arm_base')), name)
        object.__setattr__(scene, 'description', str(data.get('description', '')))
        # set after __post_init__'s checks: checked here
        object.__setattr__(scene, 'kind', checked_name(f'scene {name}: kind',
                                                       str(data.get('kind', ''))))
        return scene

    @classmethod
    def from_yaml(
        cls, path: str | Path, max_fruits: int = MAX_FRUITS, limits: YamlLimits | None = None
    ) -> 'Scene':
        """Read a scene file of at most ``max_fruits`` fruits, within ``limits``.

        ``limits`` bound the file: a regular file, its size, nesting and aliases (default
        :func:`scene_file_limits`). Every problem is a SceneError naming the file and the fruit.
        """
        path = Path(path)
        try:
            data = load_yaml_file(
                path, scene_file_limits(max_fruits) if limits is None else limits
            )
        except YamlLimitError as exc:
            raise SceneError(printable(f'cannot read scene {exc}')) from None
        return cls.from_dict(data, name=path.stem, max_fruits=max_fruits)

    @classmethod
    def from_detections(cls, positions: np.ndarray, stem_directions: np.ndarray, ripe: np.ndarray,
                        table_top_z: float, ids: Sequence[str] | None = None,
                        frame_id: str = 'arm_base') -> 'Scene':
        """Build from detections: centres (n, 3), u_stem (n, 3) and ripeness (n,).

        The roots are computed.
        """
        positions = _as_points('positions', positions)
        ids = tuple(ids) if ids is not None else tuple(str(i) for i in range(len(positions)))
        roots = stem_root_on_table(positions, stem_directions, table_top_z, ids)
        return cls(
            ids=ids,
            ripe=ripe,
            positions=positions,
            stem_roots=roots,
            table_top_z=table_top_z,
            frame_id=frame_id,
        )

    def to_dict(self) -> dict[str, Any]:
        fruits = []
        for fruit in self.fruits:
            entry: dict[str, Any] = {'id': fruit.id, 'ripe': fruit.ripe,
                                     'position': [round(float(v), 6) for v in fruit.position],
                                     'stem_root': [round(float(v), 6) for v in fruit.stem_root]}
            if fruit.stiffness is not None:
                entry['stiffness'] = fruit.stiffness
            fruits.append(entry)
        data: dict[str, Any] = {'description': self.description}
        if self.kind:
            data['kind'] = self.kind
        data.update(frame_id=self.frame_id, table_top_z=self.table_top_z, fruits=fruits)
        return data

    # -- queries ----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.ids)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {fruit_id: i for i, fruit_id in enumerate(self.ids)}

    @cached_property
    def kdtree(self) -> cKDTree:
        """KD-tree over the fruit centres, built on first use, kept with the (immutable) scene."""
        return cKDTree(self.positions)

    def neighbours(self, point: np.ndarray, radius: float) -> list[int]:
        """Return indices of the fruits within ``radius`` of ``point (3,)``.

        A few dozen fruits are searched directly (cheaper than querying a tree); more through the
        KD-tree.
        """
        if len(self) <= 64:
            offsets = self.positions - point
            limit = radius * radius
            return [
                i for i, d2 in enumerate((offsets * offsets).sum(axis=1).tolist()) if d2 <= limit
            ]
        return self.kdtree.query_ball_point(point, radius)

    def index(self, fruit_id: str) -> int:
        try:
            return self._index[fruit_id]
        except KeyError:
            raise KeyError(fruit_id) from None

    def __contains__(self, fruit_id: object) -> bool:
        return fruit_id in self._index

    def fruit(self, fruit_id: str) -> Fruit:
        return self._fruit(self.index(fruit_id))

    def _fruit(self, i: int) -> Fruit:
        stiffness = float(self.stiffness[i])
        return Fruit(
            self.ids[i],
            bool(self.ripe[i]),
            self.positions[i].copy(),
            self.stem_roots[i].copy(),
            None if math.isnan(stiffness) else stiffness,
        )

    @property
    def fruits(self) -> list[Fruit]:
        return [self._fruit(i) for i in range(len(self))]

    @property
    def ripe_ids(self) -> list[str]:
        return [self.ids[i] for i in np.flatnonzero(self.ripe)]

    @property
    def stem_directions(self) -> np.ndarray:
        """u_stem of every fruit, shape (n, 3)."""
        vectors = self.stem_roots - self.positions
        return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)

    def without(self, fruit_ids: Iterable[str]) -> 'Scene':
        """Return a copy without the given fruits (e.g. once they are picked)."""
        drop = {self.index(fruit_id) for fruit_id in fruit_ids}
        keep = np.array([i for i in range(len(self)) if i not in drop], dtype=int)
        return Scene(
            ids=tuple(self.ids[i] for i in keep),
            ripe=self.ripe[keep],
            positions=self.positions[keep],
            stem_roots=self.stem_roots[keep],
            stiffness=self.stiffness[keep],
            table_top_z=self.table_top_z,
            frame_id=self.frame_id,
            name=self.name,
            description=self.description,
            kind=self.kind,
            sigmas=self.sigmas[keep],
        )


def load_scene(value: str, max_fruits: int | None = None) -> Scene | None:
    """Return the scene of a ``scene`` parameter.

    '' is none; anything else names :func:`scene_file`'s file, read within the bounds of
    :meth:`Scene.from_yaml` and of at most ``max_fruits`` fruits (default its own bound).

    Raises
    ------
    SceneError
        Unknown name, or an unreadable, oversized or invalid file (with the file's path).
    """
    if value == '':
        return None
    path = scene_file(value)
    try:
        return Scene.from_yaml(path, max_fruits=MAX_FRUITS if max_fruits is None else max_fruits)
    except (OSError, ValueError, TypeError, KeyError) as exc:   # SceneError is a ValueError
        # the path and the reader's message may quote the file: one printable line for the log
        raise SceneError(printable(f'scene {value!r} ({path}) cannot be read: {exc}')) from None
