"""The core's ControllerMode values are the message constants AileronCommand.MODE_*.

Code off the node path relies on that identity rather than on the STR node's mapping:
``flutter_analysis.synth`` writes ``ControllerMode.value`` into ``AileronCommand.mode`` and
``StrState.mode``, and the analysis names recorded modes by those integers. The check lives
here, not in flutter_core's tests, because the ROS-free core must not import flutter_msgs.
"""

from __future__ import annotations

from flutter_analysis.bagdata import MODE_LABELS
from flutter_core.selftuner import ControllerMode
from flutter_msgs.msg import AileronCommand


def _message_modes() -> dict[str, int]:
    return {
        name.removeprefix('MODE_'): getattr(AileronCommand, name)
        for name in dir(AileronCommand)
        if name.startswith('MODE_')
    }


def test_mode_values_map_to_message_constants() -> None:
    # The same names, and each with the same value: no mode without a constant and back.
    assert {m.name: m.value for m in ControllerMode} == _message_modes()


def test_analysis_mode_names_follow_the_message_constants() -> None:
    assert dict(MODE_LABELS) == {
        AileronCommand.MODE_OPEN_LOOP: 'open loop',
        AileronCommand.MODE_FIXED_GAIN: 'fixed gain',
        AileronCommand.MODE_ADAPTIVE: 'adaptive',
    }
