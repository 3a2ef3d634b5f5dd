"""Regressions of what ``fuzz/fuzz_scenario.py`` found in the scenario loader."""

from __future__ import annotations

from pathlib import Path

import pytest

from flutter_bringup.scenario import ScenarioError, find_scenario, load_scenario


def test_a_file_that_is_not_utf8_is_a_scenario_error(tmp_path: Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_bytes(b'\xfe\xfenodes: {}\n')  # was UnicodeDecodeError
    with pytest.raises(ScenarioError, match='cannot read'):
        load_scenario(path)


def test_an_impossible_date_is_a_scenario_error(tmp_path: Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text('duration: 2001-13-45\nnodes: {}\n')  # was ValueError from PyYAML
    with pytest.raises(ScenarioError, match='not valid YAML'):
        load_scenario(path)


@pytest.mark.parametrize('key', ['str.beta', 'plant.speed_ratio', 'recorder.chunk_size'])
def test_an_integer_beyond_float_range_is_a_scenario_error(key: str) -> None:
    # --set str.beta=1000...0 (401 digits) was an OverflowError out of the parameter check.
    with pytest.raises(ScenarioError, match='too large'):
        load_scenario(find_scenario('constant_speed'), overrides={key: 10**400})
