"""Locate the parts of a run folder (``bags/<run>/``) from a run or bag path."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from .errors import AnalysisError

__all__ = ['RunPaths', 'locate_run']


class RunPaths(NamedTuple):
    """Where a run's pieces are; ``run_dir`` is ``None`` for a bare bag folder."""

    bag_dir: Path
    run_dir: Path | None

    @property
    def report_dir(self) -> Path:
        """``<run>/report`` (``<bag>/../report`` for a bare bag folder)."""
        return (self.run_dir or self.bag_dir.parent) / 'report'

    @property
    def str_parameters(self) -> Path | None:
        """``<run>/params/str.yaml`` if it exists."""
        if self.run_dir is None:
            return None
        path = self.run_dir / 'params' / 'str.yaml'
        return path if path.is_file() else None

    @property
    def name(self) -> str:
        """Run name (the run folder's name, or the bag's)."""
        return (self.run_dir or self.bag_dir).name


def _is_bag(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap'))


def locate_run(path: Path | str) -> RunPaths:
    """Accept a run folder (with ``bag/``) or a rosbag2 bag folder.

    Raises
    ------
    AnalysisError
        ``path`` does not exist or holds no bag.
    """
    p = Path(path)
    if not p.exists():
        raise AnalysisError(f'no such run or bag folder: {p}')
    if not p.is_dir():
        raise AnalysisError(f'not a folder: {p} (give a run folder or a rosbag2 bag folder)')
    if (p / 'bag').is_dir():
        return RunPaths(bag_dir=p / 'bag', run_dir=p)
    if _is_bag(p):
        parent = p.parent
        is_run = (parent / 'scenario.yaml').is_file() or (parent / 'params').is_dir()
        return RunPaths(bag_dir=p, run_dir=parent if is_run else None)
    raise AnalysisError(
        f'{p} is neither a run folder (no bag/ inside) nor a rosbag2 bag folder '
        '(no metadata.yaml or .mcap file)'
    )
