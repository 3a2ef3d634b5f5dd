"""The columnar CDR decoder agrees with rosbags' deserialiser field by field."""

from __future__ import annotations

import numpy as np

from flutter_analysis._cdr import decode_columns
from flutter_analysis.bagdata import _columns


def _state(store, i: int, frame: str = 'aileron'):
    t = store.types
    header = t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=i, nanosec=5), frame_id=frame
    )
    values = {
        'header': header,
        'sample_index': i,
        'theta': np.arange(4.0) + i,
        'beta': 0.985,
        'samples_since_release': -1,
        'p_trace': 1.5 * i,
        'p_diagonal': np.ones(4),
        'prediction_error': -0.25,
        'adaptation_enabled': bool(i % 2),
        'mode': 2,
        'rejected_samples': 3,
    }
    for name, _desc in store.get_msgdef('flutter_msgs/msg/StrState').fields:
        values.setdefault(name, 0)
    return t['flutter_msgs/msg/StrState'](**values)


def test_matches_deserialize(store) -> None:
    typ = 'flutter_msgs/msg/StrState'
    raws = [bytes(store.serialize_cdr(_state(store, i), typ)) for i in range(50)]
    cols = decode_columns(store, typ, raws)
    assert cols is not None
    for i, raw in enumerate(raws):
        msg = store.deserialize_cdr(raw, typ)
        assert cols['sample_index'][i] == msg.sample_index
        np.testing.assert_array_equal(cols['theta'][i], msg.theta)
        assert cols['adaptation_enabled'][i] == msg.adaptation_enabled
        assert cols['p_trace'][i] == msg.p_trace
        assert cols['header.stamp.sec'][i] == msg.header.stamp.sec


def test_variable_layout_falls_back(store) -> None:
    typ = 'flutter_msgs/msg/StrState'
    raws = [
        bytes(store.serialize_cdr(_state(store, i, frame='a' * (i % 9)), typ)) for i in range(20)
    ]
    assert decode_columns(store, typ, raws) is None
    assert decode_columns(store, typ, []) is None


def test_fallback_flattens_nested_fields(store) -> None:
    typ = 'flutter_msgs/msg/StrState'
    raws = [
        bytes(store.serialize_cdr(_state(store, i, frame='a' * (i % 5)), typ)) for i in range(10)
    ]
    cols = _columns(store, typ, raws)
    np.testing.assert_array_equal(cols['header.stamp.sec'], np.arange(10))
    assert cols['theta'].shape == (10, 4)
