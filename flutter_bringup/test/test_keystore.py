"""``make_keystore`` and the runner's refusal of a keystore that is missing or too open."""

from __future__ import annotations

import stat
from typing import TYPE_CHECKING

import pytest

from flutter_bringup.keystore import EXIT_REFUSED, main
from flutter_bringup.runner import check_keystore, run_scenario
from flutter_bringup.scenario import ScenarioError, find_scenario, load_scenario
from flutter_node_common.authentication import IDENTITIES, key_path

if TYPE_CHECKING:
    from pathlib import Path


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_make_keystore_writes_owner_only_keys_the_runner_accepts(tmp_path: Path) -> None:
    keystore = tmp_path / 'keys'
    assert main([str(keystore)]) == 0
    assert _mode(keystore) == 0o700
    assert all(_mode(key_path(keystore, i)) == 0o600 for i in IDENTITIES)
    check_keystore(keystore)  # raises if the runner would refuse it


def test_make_keystore_keeps_existing_keys_unless_forced(tmp_path: Path) -> None:
    keystore = tmp_path / 'keys'
    assert main([str(keystore)]) == 0
    before = key_path(keystore, 'str').read_text()
    assert main([str(keystore)]) == EXIT_REFUSED
    assert key_path(keystore, 'str').read_text() == before
    assert main([str(keystore), '--force']) == 0
    assert key_path(keystore, 'str').read_text() != before


@pytest.mark.parametrize('damage', ['world_readable_key', 'open_folder', 'missing_key'])
def test_a_secured_run_with_a_bad_keystore_is_refused_before_any_node(
    tmp_path: Path, damage: str
) -> None:
    keystore = tmp_path / 'keys'
    assert main([str(keystore)]) == 0
    if damage == 'world_readable_key':
        key_path(keystore, 'plant').chmod(0o644)
    elif damage == 'open_folder':
        keystore.chmod(0o755)
    else:
        key_path(keystore, 'supervisor').unlink()
    scenario = load_scenario(find_scenario('constant_speed'))
    assert scenario.security == 'secured'
    runs = tmp_path / 'runs'
    runs.mkdir()
    with pytest.raises(ScenarioError, match='secured run refused'):
        run_scenario(scenario, output_root=runs, keystore=keystore, echo=False)
    assert not any(runs.iterdir())  # refused before a run folder or a node
