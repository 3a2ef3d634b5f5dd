"""Fuzz target: the scenario loader, fed malformed YAML and bad values.

The input is a scenario file's bytes (seeds: the installed scenarios), plus, on a second
path, ``--set`` overrides: the input picks a run setting or a node parameter and a YAML value
text for it, parsed as ``run_scenario --set`` parses it (``yaml.safe_load``). Property:
``load_scenario`` returns a valid :class:`Scenario` or raises :class:`ScenarioError`, never
another exception; a returned scenario has a finite positive duration and an int64 seed.

``python fuzz/fuzz_scenario.py --runs N`` (atheris), ``--plain --runs N`` (seeded mutations).
"""

from __future__ import annotations

import atexit
import math
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _fuzzlib import PropertyViolation, main

from flutter_bringup.scenario import Scenario, ScenarioError, find_scenario, load_scenario

SCENARIOS = ('constant_speed', 'speed_ramp', 'stores_release', 'full_order_constant')
_DIR = Path(tempfile.mkdtemp(prefix='fuzz_scenario_'))
atexit.register(shutil.rmtree, _DIR, ignore_errors=True)
_FILE = _DIR / 'fuzzed.yaml'
#: Override keys the second path picks from (run settings and real node parameters).
KEYS = (
    'duration',
    'seed',
    'lockstep',
    'namespace',
    'expect',
    'name',
    'description',
    'bogus',
    'plant.speed_ratio',
    'plant.sample_rate',
    'plant.model',
    'str.beta',
    'str.mode',
    'str.actuator_limit',
    'str.y_limit',
    'supervisor.stores_release_time',
    'nosuch.x',
    'recorder.chunk_size',
    'str.nonexistent',
)
VALUES = (
    '.nan',
    '.inf',
    '-.inf',
    '1e308',
    '1e309',
    '1' + '0' * 400,  # an int beyond float
    '10' * 40,
    '-1',
    '0',
    'true',
    'null',
    '[]',
    '{}',
    '[1, 2]',
    "'x'",
    '2001-13-45',
    '0x7fffffffffffffff',
    '9223372036854775808',
    '5e-324',
    '!!binary AAAA',
    '&a [*a]',
    'ü',
    '"\\ud800"',
)


def seeds() -> list[bytes]:
    """The installed scenario files, and override inputs over the first."""
    out = [find_scenario(name).read_bytes() for name in SCENARIOS]
    out += [b'\x01' + bytes([k, v]) for k in range(len(KEYS)) for v in range(len(VALUES))][::7]
    return out


def _check(scenario: Scenario) -> None:
    if not (math.isfinite(scenario.duration) and scenario.duration > 0):
        raise PropertyViolation(f'loaded a scenario with duration {scenario.duration!r}')
    if not 0 <= scenario.seed < 2**63:
        raise PropertyViolation(f'loaded a scenario with seed {scenario.seed!r}')


def _load(text: bytes, overrides: dict[str, Any]) -> None:
    _FILE.write_bytes(text)
    try:
        scenario = load_scenario(_FILE, overrides=overrides)
    except ScenarioError:
        return
    except Exception as error:
        raise PropertyViolation(
            f'load_scenario raised {type(error).__name__}: {error} (overrides {overrides!r})'
        ) from error
    _check(scenario)


def test_one_input(data: bytes) -> None:
    """A scenario file, or (first byte 1) override key, value and free text on a seed file."""
    if data[:1] == b'\x01' and len(data) >= 3:
        key = KEYS[data[1] % len(KEYS)]
        text = (
            VALUES[data[2] % len(VALUES)] if len(data) == 3 else data[3:].decode('utf-8', 'replace')
        )
        try:
            value = yaml.safe_load(text)  # as run_scenario --set parses it
        except (yaml.YAMLError, ValueError):
            return  # --set refuses it before the loader (argparse)
        _load(find_scenario(SCENARIOS[data[2] % len(SCENARIOS)]).read_bytes(), {key: value})
    else:
        _load(data, {})


if __name__ == '__main__':
    sys.exit(main(test_one_input, seeds, name='scenario', prefixes=('flutter_', 'yaml')))
