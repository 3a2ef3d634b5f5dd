"""message_class: the one lookup of a generated message class, for the recorder and the player."""

from __future__ import annotations

import pytest

from flutter_recorder.errors import UnknownTypeError
from flutter_recorder.message_types import message_class


@pytest.mark.parametrize(
    'msgtype',
    ['flutter_msgs/msg/ModalSensorSample', 'rosgraph_msgs/msg/Clock', 'std_msgs/msg/Header'],
)
def test_imports_the_generated_class(msgtype: str) -> None:
    cls = message_class(msgtype)
    assert cls.__name__ == msgtype.rsplit('/', 1)[1]
    assert cls.__module__.startswith(msgtype.split('/', 1)[0])


def test_unbuilt_package_is_an_unknown_type() -> None:
    with pytest.raises(UnknownTypeError, match='not importable') as info:
        message_class('no_such_msgs/msg/Thing')
    assert isinstance(info.value.__cause__, ImportError)


def test_unknown_name_in_a_built_package() -> None:
    with pytest.raises(UnknownTypeError, match='not importable'):
        message_class('flutter_msgs/msg/NoSuchMessage')


@pytest.mark.parametrize(
    'name', ['flutter_msgs/ModalSensorSample', 'flutter_msgs/srv/ReleaseStores', 'a//b', '']
)
def test_malformed_names(name: str) -> None:
    with pytest.raises(UnknownTypeError, match='not a message type name'):
        message_class(name)
