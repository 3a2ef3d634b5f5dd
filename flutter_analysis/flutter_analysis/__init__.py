"""flutter_analysis: offline analysis of flutter-str runs (ROS-free: no rclpy).

Load a run's bag into aligned arrays (:func:`load_run`), compute metrics
(:func:`compute_metrics`), draw the paper's figures (:func:`make_figures`), write the run
report (:func:`analyze`, :func:`write_report`) and re-drive the STR core on the recorded sensor
stream (:func:`redrive`). See ``docs/analysis.md``.
"""

from __future__ import annotations

from .bagdata import Event, RunData, SequenceGap, load_run
from .errors import AnalysisError, RedriveMismatchError
from .figures import FigureFile, make_figures, plot_fig1_vs_fig2
from .metrics import Metrics, compute_metrics, known_parameter_optimum
from .redrive import RedriveResult, SignalDiff, check_reproduces, redrive
from .report import AnalysisResult, analyze, write_report
from .runfolder import RunPaths, locate_run

__all__ = [
    'AnalysisError',
    'AnalysisResult',
    'Event',
    'FigureFile',
    'Metrics',
    'RedriveMismatchError',
    'RedriveResult',
    'RunData',
    'RunPaths',
    'SequenceGap',
    'SignalDiff',
    'analyze',
    'check_reproduces',
    'compute_metrics',
    'known_parameter_optimum',
    'load_run',
    'locate_run',
    'make_figures',
    'plot_fig1_vs_fig2',
    'redrive',
    'write_report',
]
