"""The Foxglove layout of a flutter-str run, built with the Foxglove SDK's layout classes.

``python -m flutter_foxglove_bridge.layout OUT.json`` writes it; the repository keeps the
result in ``flutter_foxglove_bridge/layouts/flutter_str.json`` (a test checks that the file
is what this module builds, and that every plotted field exists in the installed messages).
Topics are in the scenarios' namespace ``/flutter``. Series are plotted against the message's
``header.stamp``: in a lockstep run that is flight time, live and in the bag alike.
"""

from __future__ import annotations

import sys
from pathlib import Path

import foxglove.layouts as fl

__all__ = [
    'ACTUATOR_LIMIT_RAD',
    'NAMESPACE',
    'build_layout',
    'layout_text',
    'main',
    'message_paths',
]

NAMESPACE = '/flutter'
#: The STR's default actuator limit [rad] (README, str parameters): the u plot's axis.
ACTUATOR_LIMIT_RAD = 0.1
_THETA = ('f0', 'f1', 'g1/g0', 'g2/g0')


def _series(topic: str, field: str, label: str, **style: object) -> fl.PlotSeries:
    return fl.PlotSeries(
        value=f'{NAMESPACE}/{topic}.{field}',
        label=label,
        timestamp_method='headerStamp',
        **style,  # type: ignore[arg-type]
    )


def _plot(title: str, series: list[fl.PlotSeries], **config: object) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(paths=series, show_legend=True, is_synced=True, **config),  # type: ignore[arg-type]
    )


def _events(title: str, series: list[tuple[str, str, str]]) -> fl.StateTransitionsPanel:
    return fl.StateTransitionsPanel(
        title=title,
        config=fl.StateTransitionsConfig(
            is_synced=True,
            show_points=True,
            paths=[
                fl.StateTransitionsSeries(
                    value=f'{NAMESPACE}/{topic}.{field}',
                    label=label,
                    timestamp_method='headerStamp',
                )
                for topic, field, label in series
            ],
        ),
    )


def _split(direction: str, *panels: fl.Content) -> fl.SplitContainer:
    return fl.SplitContainer(
        direction=direction,  # type: ignore[arg-type]
        items=[fl.SplitItem(content=p) for p in panels],
    )


def build_layout() -> fl.Layout:
    """The layout: loop signals, estimator, flight condition, events, supervisor."""
    y_u = _split(
        'column',
        _plot('y: modal sensor [g]', [_series('modal_sensor', 'y', 'y')]),
        _plot(
            f'u: aileron [rad] (axis = actuator limit ±{ACTUATOR_LIMIT_RAD:g})',
            [
                _series('aileron_command', 'commanded', 'commanded'),
                _series('aileron_command', 'applied', 'applied (limited)'),
            ],
            min_y_value=-ACTUATOR_LIMIT_RAD,
            max_y_value=ACTUATOR_LIMIT_RAD,
        ),
    )
    estimator = _split(
        'column',
        _plot(
            'θ̂ = [f0, f1, g1/ḡ0, g2/ḡ0]',
            [_series('str_state', f'theta[{i}]', name) for i, name in enumerate(_THETA)],
        ),
        _plot('trace P', [_series('str_state', 'p_trace', 'trace P')]),
        _plot('β (forgetting factor)', [_series('str_state', 'beta', 'β')]),
    )
    condition_events = _split(
        'column',
        _plot('V/Vf', [_series('flight_condition', 'speed_ratio', 'V/Vf')]),
        _events(
            'stores, mode and supervisor events',
            [
                ('flight_condition', 'stores', 'stores (0 carried, 1 released)'),
                ('stores_release', 'sample_index', 'stores release at sample'),
                ('aileron_command', 'mode', 'mode (0 open, 1 fixed, 2 adaptive)'),
                ('supervisor_events', 'action', 'supervisor action'),
                ('aileron_command', 'saturated', 'u saturated'),
            ],
        ),
        _plot(
            'deadline misses',
            [
                _series('plant_status', 'deadline_misses', 'deadline misses'),
                _series('plant_status', 'late_commands', 'late commands'),
            ],
        ),
    )
    supervisor = _split(
        'column',
        fl.DiagnosticsSummaryPanel(
            config=fl.DiagnosticsSummaryConfig(topic_to_render='/diagnostics')
        ),
        fl.DiagnosticsDetailPanel(
            title='supervisor diagnostics',
            config=fl.DiagnosticsDetailConfig(topic_to_render='/diagnostics'),
        ),
        fl.RawMessagesPanel(
            title='supervisor events',
            config=fl.RawMessagesConfig(topic_path=f'{NAMESPACE}/supervisor_events'),
        ),
    )
    return fl.Layout(content=_split('row', y_u, estimator, condition_events, supervisor))


def layout_text() -> str:
    """The layout as the repository keeps it: indented JSON, one trailing newline."""
    import json  # noqa: PLC0415

    return json.dumps(json.loads(build_layout().to_json()), indent=2, ensure_ascii=False) + '\n'


def message_paths(layout_json: str) -> list[str]:
    """Every ``/topic.field`` path the layout plots (for checks against the messages)."""
    import json  # noqa: PLC0415

    found: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if (
                    key in {'value', 'topicPath'}
                    and isinstance(value, str)
                    and value.startswith('/')
                ):
                    found.append(value)
                else:
                    walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(json.loads(layout_json))
    return found


def main(argv: list[str] | None = None) -> int:
    """Write the layout JSON to the path given (or print it)."""
    args = sys.argv[1:] if argv is None else argv
    text = layout_text()
    if args:
        Path(args[0]).write_text(text, encoding='utf-8')
    else:
        sys.stdout.write(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
