"""The full-order campaign: the paper's Figs. 3-6 and a summary table for configurations 1-3.

``python -m flutter_bringup.full_order_campaign [--out DIR] [--doc FILE] [--bags DIR]
[--configurations K ...] [--domain-id N] [--set SCENARIO:NODE.PARAM=VALUE ...]``

For every stores configuration it runs, over DDS in lockstep with the recorder, the ramp
(``full_order_ramp``), the constant 1.3 Vf (``full_order_constant``) and the open-loop
(``full_order_open_loop``) scenarios, with the plant's configuration and the STR's design
model set per configuration (``design_model(k)``, ``lambda' = 3 |b0|`` as in the scenario
files). Then, from the bags only, it draws Figs. 3-6 per configuration into ``--out`` and
writes the table (:mod:`flutter_analysis.full_order_summary`) and the figures into ``--doc``.
Runs go one after the other (a 2-core machine; other work may be benchmarked on it).
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flutter_analysis.bagdata import load_run
from flutter_analysis.full_order_summary import CampaignRow, markdown_table, summarize
from flutter_analysis.paper_figures_full_order import (
    DIVERGENCE_LIMIT_G,
    plot_fig3,
    plot_fig4,
    plot_fig5,
    plot_fig6,
)
from flutter_bringup.runner import run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_core.full_order import design_model
from flutter_core.full_order_study import design_lambda

__all__ = ['SCENARIOS', 'configuration_overrides', 'main']

# A short run can end before DDS has matched every writer with the recorder (seen once under
# load: no commands in a 4 s bag); such a run is repeated.
ATTEMPTS = 3
#: (scenario file, label in the table); the figures need all three.
SCENARIOS: tuple[tuple[str, str], ...] = (
    ('full_order_ramp', 'ramp 0.9→1.3 Vf'),
    ('full_order_constant', 'constant 1.3 Vf'),
    ('full_order_open_loop', 'open loop 1.3 Vf'),
)


def configuration_overrides(configuration: int) -> dict[str, Any]:
    """Scenario overrides that put the plant and the STR's design on ``configuration``."""
    model = design_model(configuration)
    lam = design_lambda()  # lambda = lambda'/|b0|: the rule of docs/full-order-results.md
    return {
        'plant.configuration': configuration,
        'str.design_a1': model.a1,
        'str.design_a2': model.a2,
        'str.design_b0': model.b0,
        'str.design_b1': model.b1,
        'str.lambda_prime': lam * abs(model.b0),
    }


def _incomplete(run_dir: Path) -> str:
    """What the bag lacks for the figures ('' if nothing)."""
    data = load_run(run_dir)
    checks = (
        ('sensor samples', not data.sequence_gaps),
        ('commands', bool(np.all(data.answered))),
        ('STR state', bool(np.all(np.isfinite(data.beta)))),
        ('structural state', data.structure is not None),
    )
    return ', '.join(what for what, ok in checks if not ok)


def _run(
    name: str, configuration: int, root: Path, env: dict[str, str], extra: dict[str, Any]
) -> tuple[Path, str]:
    overrides = configuration_overrides(configuration)
    overrides.update(extra)  # the user's, last
    for attempt in range(ATTEMPTS):
        overrides['name'] = f'{name}-c{configuration}' + (f'-retry{attempt}' if attempt else '')
        scenario = load_scenario(find_scenario(name), overrides=overrides)
        result = run_scenario(scenario, output_root=root, record=True, env=env, echo=False)
        failures = '; '.join(f.splitlines()[0] for f in result.failures)
        status = (
            'ok'
            if result.exit_status == 0
            else f'FAILED: {failures}'
            if failures
            else f'FAILED: {result.verdict.describe()}'
        )
        missing = _incomplete(result.run_dir) if result.ok else ''
        print(
            f'[campaign] configuration {configuration} {name}: {scenario.duration:g} s simulated '
            f'in {result.wall_time:.1f} s wall, {result.verdict.describe()}, {status}'
            + (f'; bag lacks {missing}, run again' if missing else ''),
            flush=True,
        )
        if not missing:
            break
        status = f'bag lacks {missing} after {ATTEMPTS} attempts'
    return result.run_dir, status


def _figures(configuration: int, runs: dict[str, Path], out: Path) -> list[tuple[str, Path]]:
    ramp = load_run(runs['full_order_ramp'])
    constant = load_run(runs['full_order_constant'])
    open_loop = load_run(runs['full_order_open_loop'])
    label = f' (configuration {configuration})'
    c = f'c{configuration}'
    return [
        ('Fig. 3', plot_fig3(ramp, out / f'fig3_ramp_{c}.png', label=label)),
        ('Fig. 4', plot_fig4(open_loop, out / f'fig4_open_loop_{c}.png', label=label)),
        ('Fig. 5', plot_fig5(constant, out / f'fig5_constant_{c}.png', label=label)),
        ('Fig. 6', plot_fig6(constant, out / f'fig6_parameters_{c}.png', label=label)),
    ]


def _doc(
    *,
    command: str,
    rows: list[CampaignRow],
    statuses: list[str],
    figures: dict[int, list[tuple[str, Path]]],
    doc: Path,
    wall_s: float,
) -> str:
    lines = [
        '# Full-order plant: the paper\'s Figs. 3–6 from bags, configurations 1–3',
        '',
        'Written by the campaign command (do not edit by hand; re-run it):',
        '',
        '```bash',
        '. scripts/env.sh',
        command,
        '```',
        '',
        f'It ran {len(rows)} scenarios over DDS in lockstep with the recorder, one after the '
        f'other, in {wall_s / 60.0:.1f} min wall time on this 2-core machine, then made '
        'everything below from the bags alone (`flutter_analysis.paper_figures_full_order`, '
        '`flutter_analysis.full_order_summary`). Scenarios: `full_order_ramp` (Fig. 3), '
        '`full_order_open_loop` (Fig. 4), `full_order_constant` (Figs. 5, 6), each with '
        "`plant.configuration = k` and the STR designed on `design_model(k)`, λ′ = 3·|b0|. "
        'Pitch angle and pitch rate come from the plant\'s `structural_state` topic. '
        'Switch-on is the first adaptive sample; before it the STR runs with its fixed initial '
        'gains (the scenario\'s `str.mode`), after it the supervisor has switched it.',
        '',
        '## Summary',
        '',
        markdown_table(rows),
        f'Stable: |y| never above {DIVERGENCE_LIMIT_G:g} g, rms y over the last 10 s (a third '
        'of shorter runs) at most twice that over the 10 s before, under 50 % of the last 10 s '
        'saturated (the rule of `docs/full-order-results.md`). rms y, rms u, % saturated: '
        'whole run (`flutter_analysis.metrics`; after a divergence they are meaningless but '
        'kept). Settled: `flutter_analysis.metrics` settling time after the switch to '
        'adaptive (1 s moving rms of y below twice the known-parameter optimum, '
        '`docs/analysis.md`). Figures: vertical dashed green line = STR adaptive, dash-dotted '
        f'red line = first |y| > {DIVERGENCE_LIMIT_G:g} g; after a divergence the y-ranges are '
        'cut 0.3 s after it and the traces leave the axes.',
        '',
    ]
    if any(s != 'ok' for s in statuses):
        lines += ['Runner problems:', '']
        lines += [
            f'- {r.configuration} {r.scenario}: {s}'
            for r, s in zip(rows, statuses, strict=True)
            if s != 'ok'
        ]
        lines.append('')
    for configuration, files in figures.items():
        lines += [f'## Configuration {configuration}', '']
        for paper, path in files:
            rel = Path(os.path.relpath(path.resolve(), doc.parent.resolve())).as_posix()
            lines += [f'![{paper}, configuration {configuration}]({rel})', '']
    return '\n'.join(lines)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='full_order_campaign',
        description='Run the full-order ramp, constant and open-loop scenarios for stores '
        'configurations 1-3 and write the paper\'s Figs. 3-6 and a summary table.',
    )
    parser.add_argument(
        '--out', type=Path, default=Path('docs/figures/full_order'), help='folder of the PNGs'
    )
    parser.add_argument(
        '--doc', type=Path, default=Path('docs/full-order-figures.md'), help='markdown to write'
    )
    parser.add_argument(
        '--bags', type=Path, default=Path('bags/full_order_campaign'), help='run folders go here'
    )
    parser.add_argument(
        '--configurations', type=int, nargs='+', default=[1, 2, 3], choices=[1, 2, 3]
    )
    parser.add_argument(
        '--domain-id', type=int, help='ROS_DOMAIN_ID of the runs (discovery then localhost only)'
    )
    parser.add_argument(
        '--set',
        dest='overrides',
        action='append',
        default=[],
        type=_parse_override,
        metavar='SCENARIO:NODE.PARAM=VALUE',
        help='override a parameter in one scenario, e.g. full_order_constant:str.mode=adaptive',
    )
    return parser


def _parse_override(text: str) -> tuple[str, str, Any]:
    scenario, _, rest = text.partition(':')
    key, sep, value = rest.partition('=')
    if scenario not in dict(SCENARIOS) or not sep or not key:
        raise argparse.ArgumentTypeError(
            f'expected SCENARIO:KEY=VALUE with SCENARIO one of {", ".join(dict(SCENARIOS))}, '
            f'got {text!r}'
        )
    return scenario, key, yaml.safe_load(value)


def main(argv: list[str] | None = None) -> int:
    """Entry point; 0 when every run finished and every figure was written."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    env = dict(os.environ)
    if args.domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(args.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy, conflicts with the range
    stamp = dt.datetime.now(tz=dt.UTC).strftime('%Y%m%dT%H%M%S')
    root = args.bags / stamp
    started = time.monotonic()
    rows: list[CampaignRow] = []
    statuses: list[str] = []
    figures: dict[int, list[tuple[str, Path]]] = {}
    for configuration in args.configurations:
        runs: dict[str, Path] = {}
        for name, label in SCENARIOS:
            extra = {key: value for scenario, key, value in args.overrides if scenario == name}
            folder = root / f'configuration_{configuration}'
            run_dir, status = _run(name, configuration, folder, env, extra)
            runs[name] = run_dir
            rows.append(summarize(load_run(run_dir), configuration=configuration, scenario=label))
            statuses.append(status)
        figures[configuration] = _figures(configuration, runs, args.out)
    wall = time.monotonic() - started
    command = ' '.join(['python -m flutter_bringup.full_order_campaign', *argv])
    args.doc.parent.mkdir(parents=True, exist_ok=True)
    args.doc.write_text(
        _doc(
            command=command,
            rows=rows,
            statuses=statuses,
            figures=figures,
            doc=args.doc,
            wall_s=wall,
        ),
        encoding='utf-8',
    )
    print(markdown_table(rows), end='')
    print(f'[campaign] {wall:.0f} s wall; figures in {args.out}, table in {args.doc}')
    return 0 if all(s == 'ok' for s in statuses) else 1


if __name__ == '__main__':
    raise SystemExit(main())
