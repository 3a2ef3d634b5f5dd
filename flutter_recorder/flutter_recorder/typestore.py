"""Message types for bag schemas: the ROS 2 Jazzy typestore plus flutter_msgs from .msg text.

Schemas are written as ``ros2msg`` text with every dependency definition appended (the format
``ros2 bag`` and Foxglove use), and each connection carries the RIHS01 type hash. Both come
from a rosbags :class:`~rosbags.typesys.store.Typestore`; the flutter_msgs types are
registered from the ``.msg`` files installed with the package (found through the ament
index), so the bag does not depend on the generated Python modules.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .errors import UnknownTypeError

if TYPE_CHECKING:
    from collections.abc import Iterable

    from rosbags.typesys.store import Typestore

__all__ = ['MsgSchema', 'build_typestore', 'find_msg_dirs', 'msg_schema']

#: Interface packages of the project whose .msg files are registered on top of ROS2_JAZZY.
CUSTOM_PACKAGES: tuple[str, ...] = ('flutter_msgs',)


class MsgSchema(NamedTuple):
    """What a bag needs to describe one message type."""

    msgtype: str
    encoding: str  # 'ros2msg'
    text: str  # definition with dependencies, rosbag2/MCAP concatenated format
    rihs01: str  # 'RIHS01_<hex>'


def find_msg_dirs(packages: Iterable[str] = CUSTOM_PACKAGES) -> dict[str, Path]:
    """Return ``{package: share/<package>/msg}`` for installed interface packages."""
    from ament_index_python.packages import (  # noqa: PLC0415 (only needed here)
        PackageNotFoundError,
        get_package_share_directory,
    )

    dirs: dict[str, Path] = {}
    for package in packages:
        try:
            share = Path(get_package_share_directory(package))
        except PackageNotFoundError as err:
            msg = f'interface package {package!r} is not installed (source the colcon overlay)'
            raise UnknownTypeError(msg) from err
        dirs[package] = share / 'msg'
    return dirs


def build_typestore(msg_dirs: dict[str, Path] | None = None) -> Typestore:
    """Return a ROS2_JAZZY typestore with the project's message types registered.

    Args:
        msg_dirs: ``{package: folder of .msg files}``; default: found with the ament index.

    Raises:
        UnknownTypeError: A package is not installed or has no .msg files.

    """
    store = get_typestore(Stores.ROS2_JAZZY)
    dirs = find_msg_dirs() if msg_dirs is None else msg_dirs
    types = {}
    for package, folder in dirs.items():
        files = sorted(Path(folder).glob('*.msg'))
        if not files:
            msg = f'no .msg files for {package!r} in {folder}'
            raise UnknownTypeError(msg)
        for path in files:
            types.update(
                get_types_from_msg(path.read_text(encoding='utf-8'), f'{package}/msg/{path.stem}')
            )
    store.register(types)
    return store


def msg_schema(store: Typestore, msgtype: str) -> MsgSchema:
    """Return the schema text and type hash of ``msgtype``.

    Raises:
        UnknownTypeError: The type is not in the typestore.

    """
    if msgtype not in store.types:
        msg = (
            f'message type {msgtype!r} is not in the typestore (is its interface package '
            'built, up to date and sourced?)'
        )
        raise UnknownTypeError(msg)
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return MsgSchema(msgtype, 'ros2msg', text, store.hash_rihs01(msgtype))
