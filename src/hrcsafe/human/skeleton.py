"""The human skeleton: joint set, bone tree and the 12 capsules (paper Section 5.2, Fig. 5).

The skeleton is data (``human/data/skeleton.toml``), read once into a frozen :class:`Skeleton`.
Joint arrays throughout hrcsafe have shape ``(n_joints, 3)`` in the order of
:attr:`Skeleton.joint_names`; capsule arrays have shape ``(12, ...)`` in the order of
:attr:`Skeleton.capsule_names`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import MAX_SETTINGS_FILE_BYTES, read_limited
from hrcsafe.errors import ConfigError, GeometryError, TrackingError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


#: Longest bone [m] assumed when a skeleton gives no ``max_bone_m`` (a long adult thigh).
DEFAULT_MAX_BONE_M = 0.6


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Joint set, bone tree and capsule map of the tracked human.

    Attributes
    ----------
    joint_names : tuple of str
        Joint names, root first, parents before children.
    parents : IntArray, shape (J,)
        Index of each joint's parent (-1 for the root). The bone ``parents[j] -> j`` is the link
        whose first joint J_a is the parent and whose second joint J_a+1 is ``j`` (Section 6.3).
    capsule_names : tuple of str
        The 12 capsule names.
    capsule_proximal, capsule_distal : IntArray, shape (12,)
        Joint indices of each capsule's end points (J_a and J_a+1).
    capsule_radius : FloatArray, shape (12,)
        Capsule radii [m].
    max_bone_m : FloatArray, shape (J,), optional
        Per joint, the longest the bone ending at it can be on an adult [m] (0 at the root): the
        bound the hidden-body-part rule uses for a bone never measured at set-up.  ``None``:
        :data:`DEFAULT_MAX_BONE_M` for every bone.
    mirror : IntArray, shape (J,), optional
        Per joint, the joint on the other side of the body (``l_hip`` for ``r_hip``), -1 for a
        joint without one (the spine, the head).  A mirrored pair's parents are the same joint
        or mirror each other, so the bones ending at the two are mirror bones.  ``None``: no
        joint has a mirror.
    """

    joint_names: tuple[str, ...]
    parents: IntArray
    capsule_names: tuple[str, ...]
    capsule_proximal: IntArray
    capsule_distal: IntArray
    capsule_radius: FloatArray
    max_bone_m: FloatArray | None = None
    mirror: IntArray | None = None

    def max_bone_lengths(self) -> FloatArray:
        """:attr:`max_bone_m`, or :data:`DEFAULT_MAX_BONE_M` per bone when it is not given
        (0 at the root)."""
        if self.max_bone_m is not None:
            return np.asarray(self.max_bone_m, dtype=float)
        return np.where(self.parents >= 0, DEFAULT_MAX_BONE_M, 0.0)

    def mirror_joints(self) -> IntArray:
        """:attr:`mirror`, or -1 for every joint when it is not given."""
        if self.mirror is not None:
            return np.asarray(self.mirror, dtype=np.int64)
        return np.full(len(self.joint_names), -1, dtype=np.int64)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_capsules(self) -> int:
        return len(self.capsule_names)

    @property
    def bones(self) -> IntArray:
        """Bones as ``(n_bones, 2)`` pairs ``(J_a, J_a+1)`` of joint indices, root outwards."""
        child = np.flatnonzero(self.parents >= 0)
        return np.stack([self.parents[child], child], axis=1)

    def joint_index(self, name: str) -> int:
        """Index of joint ``name``; raises :class:`TrackingError` naming the valid joints."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise TrackingError(
                f"unknown joint {name!r}; valid joints are {', '.join(self.joint_names)}"
            ) from None

    def capsule_index(self, name: str) -> int:
        """Index of capsule ``name``; raises :class:`TrackingError` naming the valid ones."""
        try:
            return self.capsule_names.index(name)
        except ValueError:
            raise TrackingError(
                f"unknown capsule {name!r}; valid capsules are {', '.join(self.capsule_names)}"
            ) from None

    def stacked_capsules(self, n_joints: int) -> tuple[IntArray, IntArray, FloatArray]:
        """Proximal joint, distal joint and radius [m] of every capsule of ``P`` people whose
        joints are stacked (``n_joints = P * J``): capsule ``C p + c`` is capsule ``c`` of
        person ``p``.

        Raises
        ------
        GeometryError
            When ``n_joints`` is not a positive multiple of the skeleton's joints.
        """
        J = self.n_joints
        P, rem = divmod(int(n_joints), J)
        if rem or P < 1:
            raise GeometryError(
                f"a human state for this skeleton has a multiple of {J} joints (one block per "
                f"person), got {n_joints}"
            )
        off = (np.arange(P, dtype=np.int64) * J)[:, None]
        return (
            (self.capsule_proximal[None, :] + off).ravel(),
            (self.capsule_distal[None, :] + off).ravel(),
            np.tile(self.capsule_radius, P),
        )

    def capsule_endpoints(self, positions: FloatArray) -> tuple[FloatArray, FloatArray]:
        """End points ``(a, b)``, each ``(12, 3)`` [m], of the capsules for joint positions.

        ``positions`` may carry leading batch dimensions: ``(..., J, 3)`` gives ``(..., 12, 3)``.
        """
        return positions[..., self.capsule_proximal, :], positions[..., self.capsule_distal, :]

    def capsule_valid(self, joint_valid: BoolArray) -> BoolArray:
        """A capsule is valid when both its joints are valid."""
        return joint_valid[..., self.capsule_proximal] & joint_valid[..., self.capsule_distal]


def load_skeleton(path: str | Path | None = None) -> Skeleton:
    """Read a skeleton definition (TOML); the packaged default when ``path`` is ``None``."""
    if path is None:
        return default_skeleton()
    try:
        text = read_limited(path, MAX_SETTINGS_FILE_BYTES).decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GeometryError(f"cannot read skeleton file {str(path)!r}: {exc}") from None
    return _parse_skeleton(text, str(path))


@lru_cache(maxsize=1)
def default_skeleton() -> Skeleton:
    """The packaged 17-joint, 12-capsule skeleton (read once)."""
    text = resources.files("hrcsafe.human").joinpath("data/skeleton.toml").read_text()
    return _parse_skeleton(text, "hrcsafe/human/data/skeleton.toml")


#: Most joints and capsules a skeleton file may define.
MAX_SKELETON_PARTS = 256


def _tables(data: dict[str, object], key: str, source: str) -> list[dict[str, object]]:
    """``data[key]``: a non-empty array of tables, each with a non-empty string ``name``."""
    items = data.get(key)
    if (
        not isinstance(items, list)
        or not 0 < len(items) <= MAX_SKELETON_PARTS
        or not all(isinstance(t, dict) for t in items)
    ):
        raise ConfigError(
            f"{source}:{key}", items, f"[[{key}]] tables (1 to {MAX_SKELETON_PARTS} of them)"
        )
    for k, t in enumerate(items):
        name = t.get("name")
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{source}:{key}[{k}].name", name, "a non-empty string")
    return items


def _parse_skeleton(text: str, source: str) -> Skeleton:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, None, f"a TOML document ({exc})") from None
    joints = _tables(data, "joints", source)
    capsules = _tables(data, "capsules", source)
    names = tuple(str(j["name"]) for j in joints)
    if len(set(names)) != len(names):
        raise ConfigError(f"{source}:joints", names, "unique joint names")
    parents = []
    max_bone = []
    for k, j in enumerate(joints):
        parent = j.get("parent", "")
        if not isinstance(parent, str):
            raise ConfigError(f"{source}:joints.{names[k]}.parent", parent, "a joint's name")
        m = j.get("max_bone_m", 0.0 if parent == "" else DEFAULT_MAX_BONE_M)
        if isinstance(m, bool) or not isinstance(m, int | float) or not 0.0 <= m <= 2.0:
            raise ConfigError(f"{source}:joints.{names[k]}.max_bone_m", m, "a length in [0, 2] m")
        max_bone.append(float(m))
        if parent == "":
            parents.append(-1)
            continue
        if parent not in names[:k]:
            raise ConfigError(
                f"{source}:joints.{names[k]}.parent", parent, "a joint listed before this one"
            )
        parents.append(names.index(parent))
    if parents.count(-1) != 1 or parents[0] != -1:
        raise ConfigError(f"{source}:joints", parents, "exactly one root, listed first")
    mirror = _parse_mirrors(joints, names, parents, source)
    cnames, prox, dist, rad = [], [], [], []
    for c in capsules:
        for key in ("proximal", "distal"):
            if c.get(key) not in names:
                raise ConfigError(f"{source}:capsules.{c.get('name')}.{key}", c.get(key), "a joint")
        r = c.get("radius", -1.0)
        if isinstance(r, bool) or not isinstance(r, int | float) or not 0.0 < r <= 1.0:
            raise ConfigError(
                f"{source}:capsules.{c.get('name')}.radius", r, "a radius in (0, 1] m"
            )
        r = float(r)
        cnames.append(str(c["name"]))
        prox.append(names.index(c["proximal"]))
        dist.append(names.index(c["distal"]))
        rad.append(r)
    return Skeleton(
        joint_names=names,
        parents=np.asarray(parents, dtype=np.int64),
        capsule_names=tuple(cnames),
        capsule_proximal=np.asarray(prox, dtype=np.int64),
        capsule_distal=np.asarray(dist, dtype=np.int64),
        capsule_radius=np.asarray(rad, dtype=np.float64),
        max_bone_m=np.asarray(max_bone, dtype=np.float64),
        mirror=mirror,
    )


def _parse_mirrors(
    joints: list[dict[str, object]], names: tuple[str, ...], parents: list[int], source: str
) -> IntArray:
    """The joints' ``mirror`` keys as a symmetric index array (-1: no mirror), checked: a
    mirror is another joint, not the root, named once, and the pair's parents are the same
    joint or mirror each other."""
    mirror = np.full(len(names), -1, dtype=np.int64)
    for k, j in enumerate(joints):
        other = j.get("mirror")
        if other is None:
            continue
        key = f"{source}:joints.{names[k]}.mirror"
        if not isinstance(other, str) or other not in names or other == names[k]:
            raise ConfigError(key, other, "the name of another joint")
        m = names.index(other)
        if parents[k] < 0 or parents[m] < 0:
            raise ConfigError(key, other, "a joint other than the root (the root has no bone)")
        if mirror[k] >= 0 or mirror[m] >= 0:
            raise ConfigError(key, other, "a joint in no other mirrored pair (each pair once)")
        mirror[k], mirror[m] = m, k
    for k, m in enumerate(mirror.tolist()):
        pk, pm = parents[k], parents[m] if m >= 0 else -1
        if m >= 0 and pk != pm and mirror[pk] != pm:
            raise ConfigError(
                f"{source}:joints.{names[k]}.mirror",
                names[m],
                f"a joint whose parent ({names[pm]}) is {names[pk]} or its mirror",
            )
    return mirror
