"""The results store: atomic parts, crash leftovers, the lock, the campaign identity."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from flutter_campaign import store as store_module
from flutter_campaign.engine import run_chunk
from flutter_campaign.errors import ResultsError
from flutter_campaign.points import CampaignPoint
from flutter_campaign.rows import ROW_SCHEMA, canonical_rows
from flutter_campaign.simulate import SIMULATOR
from flutter_campaign.store import MANIFEST, ResultStore, StoreIdentity

POINTS = [
    CampaignPoint(controller=c, seed=s, duration=0.5)
    for c in ("fixed_gain", "adaptive")
    for s in range(3)
]
IDENTITY = StoreIdentity("t", "set-a", len(POINTS), SIMULATOR)


@pytest.fixture(scope="module")
def tables() -> list[pa.Table]:
    return [run_chunk(POINTS[:3]), run_chunk(POINTS[3:])]


def test_parts_round_trip_and_the_manifest_lists_them(
    tmp_path: Path, tables: list[pa.Table]
) -> None:
    with ResultStore(tmp_path) as store:
        store.bind(IDENTITY)
        for t in tables:
            store.write_part(t)
        assert store.done_ids() == {p.id for p in POINTS}
    with ResultStore(tmp_path) as store:
        assert store.rows == len(POINTS)
        assert store.identity == IDENTITY
        assert canonical_rows(store.read()) == canonical_rows(pa.concat_tables(tables))
    # Any Parquet reader given the directory reads exactly the rows.
    assert canonical_rows(pq.read_table(tmp_path)) == canonical_rows(pa.concat_tables(tables))
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    assert manifest["rows"] == len(POINTS)
    assert [p["rows"] for p in manifest["parts"]] == [3, 3]
    assert manifest["simulator"] == SIMULATOR


def test_a_crash_mid_write_leaves_no_part(
    tmp_path: Path, tables: list[pa.Table], monkeypatch: pytest.MonkeyPatch
) -> None:
    with ResultStore(tmp_path) as store:
        store.bind(IDENTITY)
        store.write_part(tables[0])

    def half_write(table: pa.Table, where: Path) -> None:
        Path(where).write_bytes(b"PAR1 half a file")  # what a kill mid-write leaves
        raise KeyboardInterrupt  # stands for the process dying here

    monkeypatch.setattr(store_module.pq, "write_table", half_write)
    with ResultStore(tmp_path) as store, pytest.raises(KeyboardInterrupt):
        store.write_part(tables[1])
    monkeypatch.undo()
    with ResultStore(tmp_path) as store:  # the next run: the half file is not a part
        assert store.done_ids() == {p.id for p in POINTS[:3]}
        store.write_part(tables[1])
        assert store.rows == len(POINTS)
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_crash_between_part_and_manifest_loses_nothing(
    tmp_path: Path, tables: list[pa.Table], monkeypatch: pytest.MonkeyPatch
) -> None:
    with ResultStore(tmp_path) as store:
        store.bind(IDENTITY)
        monkeypatch.setattr(store, "_write_manifest", lambda: None)  # dies before the manifest
        store.write_part(tables[0])
    with ResultStore(tmp_path) as store:
        assert store.done_ids() == {p.id for p in POINTS[:3]}


def test_one_writer_at_a_time(tmp_path: Path) -> None:
    with ResultStore(tmp_path), pytest.raises(ResultsError, match="another campaign process"):
        ResultStore(tmp_path).open()
    with ResultStore(tmp_path):  # released on close
        pass


def test_ids_are_never_written_twice(tmp_path: Path, tables: list[pa.Table]) -> None:
    with ResultStore(tmp_path) as store:
        store.bind(IDENTITY)
        store.write_part(tables[0])
        with pytest.raises(ResultsError, match="already written"):
            store.write_part(tables[0].slice(1, 1))
        with pytest.raises(ResultsError, match="row schema"):
            store.write_part(tables[1].drop_columns(["error"]))
        with pytest.raises(ResultsError, match="bind"):
            ResultStore(tmp_path / "other").open().write_part(tables[1])


def test_a_directory_of_another_campaign_is_refused(tmp_path: Path, tables: list[pa.Table]) -> None:
    with ResultStore(tmp_path) as store:
        store.bind(IDENTITY)
        store.write_part(tables[0])
    cases = [
        (StoreIdentity("u", "set-a", 6, SIMULATOR), "holds campaign 't'"),
        (StoreIdentity("t", "set-b", 6, SIMULATOR), "the file changed"),
        (StoreIdentity("t", "set-a", 6, "batch/1"), "rows of simulator"),
    ]
    for identity, message in cases:
        with ResultStore(tmp_path) as store, pytest.raises(ResultsError, match=message):
            store.bind(identity)
    with ResultStore(tmp_path) as store:  # --extend: the same campaign with more points
        store.bind(StoreIdentity("t", "set-b", 9, SIMULATOR), extend=True)
        assert store.rows == 3
    assert ROW_SCHEMA.names[0] == "id"
