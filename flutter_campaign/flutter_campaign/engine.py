"""The campaign engine: points in chunks on a Dask cluster, rows written by the client.

* :func:`open_client` -- an embedded :class:`distributed.LocalCluster` (worker processes,
  one thread each) or, with ``scheduler``, an existing cluster; the same code runs on both.
* :func:`evaluate_chunks` / :func:`evaluate` -- run any list of points on the cluster and get
  their rows (one table per finished chunk, or one table for all). This is what a campaign, a
  worst-case search or a confirmation run builds on. ``simulator`` picks the seam's simulator
  (:data:`~flutter_campaign.simulate.SIMULATORS`: ``batch`` by default, or ``scalar``).
* :func:`run_campaign` -- a campaign into a :class:`~flutter_campaign.store.ResultStore`:
  skips the ids already written (resume), writes one part file per finished chunk, shows
  progress.

Fault tolerance. Workers only compute: a task returns the chunk's table to the client and
writes nothing, and the client writes each finished chunk atomically. A worker killed
mid-chunk therefore leaves nothing half-written; the scheduler reruns its tasks on the other
workers (and on the one its nanny restarts), up to ``distributed.scheduler.allowed-failures``
times per task, after which the campaign stops with :class:`EngineError` and the rows
written so far stay. A client that dies loses only the chunks in flight: rerun the same
command to resume.

Determinism. A row depends only on its point: every run builds its own plant and controller
from the point's factors and seeds its noise from the point's seed, and a chunk is just a
list of points, so chunk size, worker count and order change nothing (tested).
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from . import simulate
from .errors import EngineError
from .points import CampaignPoint
from .rows import ROW_SCHEMA, to_table
from .store import ResultStore, StoreIdentity

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "DEFAULT_CHUNK",
    "CampaignRun",
    "chunked",
    "dashboard_status",
    "evaluate",
    "evaluate_chunks",
    "open_client",
    "run_campaign",
    "run_chunk",
]

#: Points per task of the default simulator (:data:`~flutter_campaign.simulate.DEFAULT_CHUNKS`
#: has both: 32 for the scalar seam, ~0.1-1 s of work at a few seconds of simulated time per
#: run; 512 for the batch, whose set-up and task overhead are per call).
DEFAULT_CHUNK = simulate.DEFAULT_CHUNKS[simulate.DEFAULT_SIMULATOR]


def chunked(points: Sequence[CampaignPoint], size: int) -> list[tuple[CampaignPoint, ...]]:
    """``points`` cut into consecutive chunks of at most ``size``."""
    if size < 1:
        raise ValueError(f"chunk size must be >= 1, got {size}")
    return [tuple(points[i : i + size]) for i in range(0, len(points), size)]


def run_chunk(
    points: Sequence[CampaignPoint], simulator: str = simulate.DEFAULT_SIMULATOR
) -> pa.Table:
    """The task: simulate ``points`` through the seam and return their rows (no I/O)."""
    return to_table(points, simulate.simulate_points(points, simulator=simulator))


@contextlib.contextmanager
def open_client(
    *,
    scheduler: str | None = None,
    workers: int = 2,
    dashboard_address: str | None = ":8787",
) -> Iterator[Client]:
    """A Dask client: of an existing cluster (``scheduler``) or of an embedded one.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``). Its workers must run in this
        project's environment (they import ``flutter_campaign``).
    workers : int
        Embedded cluster: number of worker processes (one thread each: the simulation is
        pure Python, so processes, not threads, give parallelism).
    dashboard_address : str or None
        Embedded cluster: where to serve the dashboard (``":0"``: any free port; ``None``:
        no dashboard).
    """
    from distributed import Client, LocalCluster  # noqa: PLC0415 - heavy; only when needed

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=dashboard_address,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _has_bokeh() -> bool:
    return importlib.util.find_spec("bokeh") is not None


def dashboard_status(client: Client) -> str:
    """One line: where the scheduler's dashboard is, or why there is none."""
    services = client.scheduler_info().get("services", {})
    if "dashboard" not in services:
        return "dashboard: not running (no dashboard address)"
    link = client.dashboard_link
    if client.run_on_scheduler(_has_bokeh):
        return f"dashboard: {link}"
    base = link.rsplit("/", 1)[0]
    return (
        f"dashboard: not available (bokeh is not installed where the scheduler runs); "
        f"task and worker pages: {base}/info/main/workers.html"
    )


def evaluate_chunks(
    points: Sequence[CampaignPoint],
    *,
    client: Client,
    chunk: int = DEFAULT_CHUNK,
    in_flight: int | None = None,
    simulator: str = simulate.DEFAULT_SIMULATOR,
) -> Iterator[pa.Table]:
    """Run ``points`` on the cluster; yield each chunk's rows as soon as it is finished.

    Parameters
    ----------
    points : sequence of CampaignPoint
        The runs.
    client : distributed.Client
        The cluster.
    chunk : int
        Points per task.
    in_flight : int, optional
        Tasks submitted ahead (default: twice the cluster's threads, at least 4): bounds the
        client's and the scheduler's memory for campaigns of millions of runs.
    simulator : str
        The seam's simulator (:data:`~flutter_campaign.simulate.SIMULATORS`).

    Raises
    ------
    EngineError
        If a task killed its workers more often than the scheduler allows.
    """
    from distributed import as_completed  # noqa: PLC0415
    from distributed.scheduler import KilledWorker  # noqa: PLC0415

    simulate.simulator_id(simulator)  # refuse an unknown name before anything runs
    chunks = iter(chunked(points, chunk))
    window = in_flight or max(4, 2 * sum(client.nthreads().values()))

    def submit(c: tuple[CampaignPoint, ...]) -> Any:
        key = f"campaign-chunk-{simulator}-{c[0].id}-{c[-1].id}-{len(c)}"
        return client.submit(run_chunk, c, simulator, key=key)

    pending = as_completed([submit(c) for c in _take(chunks, window)], with_results=True)
    try:
        for _future, table in pending:
            yield table
            for c in _take(chunks, 1):
                pending.add(submit(c))
    except KilledWorker as exc:
        raise EngineError(
            f"a chunk killed every worker it ran on ({exc}); the rows written so far are kept"
        ) from exc


def _take(it: Iterator[tuple[CampaignPoint, ...]], n: int) -> list[tuple[CampaignPoint, ...]]:
    out = []
    for c in it:
        out.append(c)
        if len(out) == n:
            break
    return out


def evaluate(
    points: Sequence[CampaignPoint],
    *,
    client: Client,
    chunk: int = DEFAULT_CHUNK,
    simulator: str = simulate.DEFAULT_SIMULATOR,
) -> pa.Table:
    """The rows of ``points`` (:data:`~flutter_campaign.rows.ROW_SCHEMA`) in their order."""
    tables = list(evaluate_chunks(points, client=client, chunk=chunk, simulator=simulator))
    table = pa.concat_tables(tables) if tables else ROW_SCHEMA.empty_table()
    where = {pid: i for i, pid in enumerate(table.column("id").to_pylist())}
    return table.take([where[p.id] for p in points])


@dataclass(frozen=True)
class CampaignRun:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    total : int
        Points of the campaign.
    already_done : int
        Points found written at the start (skipped).
    ran : int
        Points run and written now.
    parts : int
        Part files written now.
    seconds : float
        Wall time of the runs (cluster start-up excluded).
    """

    total: int
    already_done: int
    ran: int
    parts: int
    seconds: float

    @property
    def runs_per_second(self) -> float:
        """Throughput of this invocation."""
        return self.ran / self.seconds if self.seconds > 0 else math.nan


def run_campaign(
    points: Sequence[CampaignPoint],
    store: ResultStore,
    *,
    identity: StoreIdentity,
    client: Client,
    chunk: int = DEFAULT_CHUNK,
    extend: bool = False,
    progress: bool = True,
    on_part: Callable[[pa.Table], None] | None = None,
    simulator: str = simulate.DEFAULT_SIMULATOR,
) -> CampaignRun:
    """Run the points not yet in ``store`` and write their rows, one part per chunk.

    Parameters
    ----------
    points : sequence of CampaignPoint
        The campaign's points (unique ids).
    store : ResultStore
        An open store; :meth:`~ResultStore.bind` is called with ``identity`` and ``extend``.
    identity : StoreIdentity
        The campaign being written.
    client : distributed.Client
        The cluster.
    chunk : int
        Points per task.
    extend : bool
        See :meth:`ResultStore.bind`.
    progress : bool
        Show a progress bar (runs done, runs/s, ETA) on stderr.
    on_part : callable, optional
        Called with each chunk's table after it is written (tests, live monitors).
    simulator : str
        The seam's simulator; ``identity.simulator`` must name it
        (:func:`~flutter_campaign.simulate.simulator_id`).

    Raises
    ------
    ValueError
        If ``identity`` names another simulator than ``simulator``.
    """
    if identity.simulator != simulate.simulator_id(simulator):
        raise ValueError(
            f"identity names simulator {identity.simulator!r}, the run uses {simulator!r} "
            f"({simulate.simulator_id(simulator)!r})"
        )
    store.bind(identity, extend=extend)
    done = store.done_ids()
    todo = [p for p in points if p.id not in done]
    already = len(points) - len(todo)
    bar = _progress_bar(len(points), already, enabled=progress)
    t0 = time.perf_counter()
    ran = parts = 0
    try:
        for table in evaluate_chunks(todo, client=client, chunk=chunk, simulator=simulator):
            store.write_part(table)
            ran += table.num_rows
            parts += 1
            bar.update(table.num_rows)
            if on_part is not None:
                on_part(table)
    finally:
        bar.close()
    return CampaignRun(len(points), already, ran, parts, time.perf_counter() - t0)


def _progress_bar(total: int, initial: int, *, enabled: bool) -> Any:
    from tqdm import tqdm  # noqa: PLC0415

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc="runs",
        file=sys.stderr,
        disable=not enabled,
        smoothing=0.05,
        dynamic_ncols=True,
    )
