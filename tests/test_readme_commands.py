"""Every command the README shows works as shown, in a clean shell after ``. scripts/env.sh``.

The README's ``bash`` blocks are read the way the project's before-stop check reads them (the
first word of each line, comments dropped). Each command must be found in a shell started with
nothing but a minimal PATH (``env -i``), and answer ``--help``; a path must be an executable.
The lines themselves are then run where that is cheap: the bag and analysis tools on a small
synthetic run, ``run_scenario`` with ``--check`` (the scenario and its overrides validated,
nothing started).
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import yaml

from flutter_analysis.synth import simulate, write_run

if TYPE_CHECKING:
    from collections.abc import Callable

REPO = Path(__file__).resolve().parents[1]
README = REPO / 'README.md'
_BLOCK = re.compile(r'^```(bash|sh|console)\s*$')
#: Words that are not commands to look up: the shell's own, and ``ros2``, which the README
#: shows for a standard Jazzy install and says does not exist here.
_NOT_LOOKED_UP = {'.', 'source', 'cd', 'export', 'set', 'ros2'}
_CLEAN_PATH = '/usr/local/bin:/usr/bin:/bin'


def readme_lines() -> list[str]:
    """Command lines of the README's shell blocks, comments removed."""
    lines, inside = [], False
    for line in README.read_text(encoding='utf-8').splitlines():
        if line.startswith('```'):
            inside = not inside and bool(_BLOCK.match(line))
            continue
        command = line.split('#', 1)[0].strip()
        if inside and command:
            lines.append(command)
    return lines


LINES = readme_lines()
WORDS = sorted({line.split()[0] for line in LINES} - _NOT_LOOKED_UP)
COMMANDS = [w for w in WORDS if '/' not in w]
PATHS = [w for w in WORDS if '/' in w]


def clean_shell(
    command: str, *, cwd: Path, home: Path, extra_env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """``command`` in ``cwd`` in a fresh bash after ``. scripts/env.sh``, as ``env -i`` gives."""
    script = f'cd {shlex.quote(str(REPO))} && . scripts/env.sh && cd {shlex.quote(str(cwd))} && '
    env = {'HOME': str(home), 'PATH': _CLEAN_PATH, **(extra_env or {})}
    return subprocess.run(
        ['bash', '-c', script + command],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_the_readme_shows_the_tools() -> None:
    """The parsing finds what the README shows (else the tests below would check nothing)."""
    assert {'run_scenario', 'analyze', 'bag_info', 'bag_recover', 'bag_play', 'redrive'} <= set(
        COMMANDS
    )
    assert 'scripts/main' in PATHS


@pytest.mark.timeout(120)
@pytest.mark.parametrize('command', COMMANDS)
def test_command_is_found_and_answers_help(command: str, tmp_path: Path) -> None:
    done = clean_shell(f'command -v {command} && {command} --help', cwd=tmp_path, home=tmp_path)
    assert done.returncode == 0, f'{command}: {done.stdout}{done.stderr}'
    assert f'usage: {command}' in done.stdout


@pytest.mark.parametrize('path', PATHS)
def test_path_is_an_executable(path: str) -> None:
    target = REPO / path
    assert target.is_file(), f'{path} does not exist (build the workspace: scripts/setup)'
    assert target.stat().st_mode & 0o111, f'{path} is not executable'


# -- the lines themselves, where cheap ---------------------------------------------------------


@pytest.fixture(scope='module')
def synthetic_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s run folder (fixed gain at 1.3 Vf), written as the runner would."""
    return write_run(tmp_path_factory.mktemp('readme') / 'run', simulate(steps=200, seed=1))


def _recover(work: Path) -> None:
    (work / 'bags' / 'run' / 'bag' / 'metadata.yaml').unlink()  # as a killed recorder leaves it


def _scenario_files(line: str, work: Path) -> None:
    for word in shlex.split(line):
        if word.endswith('.yaml'):
            shutil.copy(REPO / 'flutter_bringup' / 'scenarios' / 'stores_release.yaml', work / word)


def _check_scenario(line: str, out: str, work: Path) -> None:
    doc = yaml.safe_load(out)
    assert doc['nodes']['plant']['package'] == 'flutter_plant_node'
    words = shlex.split(line)
    overrides = [words[i + 1] for i, word in enumerate(words[:-1]) if word == '--set']
    for key, value in (override.split('=', 1) for override in overrides):
        node, param = key.split('.', 1)
        assert doc['nodes'][node]['parameters'][param] == yaml.safe_load(value), key
    if '--seed' in words:
        assert doc['seed'] == int(words[words.index('--seed') + 1])
    assert doc['security'] == ('unsecured' if '--unsecured' in words else 'secured')


def _check_recovered(line: str, out: str, work: Path) -> None:
    assert (work / 'bags' / 'run' / 'bag' / 'metadata.yaml').is_file()


def _check_report(line: str, out: str, work: Path) -> None:
    report = work / 'bags' / 'run' / 'report' / 'report.md'
    assert report.read_text().startswith('# Run report: run: stable')


#: command -> (what the line needs first, how its result is checked, what is appended).
_RUNNABLE: dict[str, tuple[Callable[..., None] | None, Callable[[str, str, Path], None], str]] = {
    'analyze': (None, _check_report, ''),
    'bag_info': (None, lambda line, out, work: 'modal_sensor' in out or pytest.fail(out), ''),
    'redrive': (None, lambda line, out, work: 'result: ' in out or pytest.fail(out), ''),
    'bag_recover': (lambda line, work: _recover(work), _check_recovered, ''),
    'bag_play': (None, lambda line, out, work: 'published' in out or pytest.fail(out), ''),
    'run_scenario': (_scenario_files, _check_scenario, ' --check'),
}
RUNNABLE_LINES = [line for line in LINES if line.split()[0] in _RUNNABLE]


def test_the_runnable_lines_cover_every_tool() -> None:
    assert {line.split()[0] for line in RUNNABLE_LINES} == set(_RUNNABLE)


@pytest.mark.timeout(180)
@pytest.mark.parametrize('line', RUNNABLE_LINES)
def test_readme_line_runs(
    line: str, synthetic_run: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    """The line as the README shows it, with ``bags/<run>`` a small synthetic run."""
    work = tmp_path / 'work'
    shutil.copytree(synthetic_run, work / 'bags' / 'run')
    prepare, check, appended = _RUNNABLE[line.split(maxsplit=1)[0]]
    if prepare is not None:
        prepare(line, work)
    command = line.replace('<run>', 'run') + appended
    isolation = {k: ros_env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    done = clean_shell(command, cwd=work, home=tmp_path, extra_env=isolation)
    assert done.returncode == 0, f'{command}\n{done.stdout}\n{done.stderr}'
    check(line, done.stdout, work)
