"""Process helpers of the recorder's integration tests: start, watch and stop, all bounded."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).parent
PUBLISHER = HERE / 'graph_publisher.py'
LISTENER = HERE / 'graph_listener.py'
NAMESPACE = '/flutter'
SENSOR = f'{NAMESPACE}/modal_sensor'


class Proc:
    """A child process whose output goes to files (no pipe can fill up and block it)."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], logdir: Path) -> None:
        self.name = name
        self.out_path = logdir / f'{name}.out'
        self.err_path = logdir / f'{name}.err'
        with self.out_path.open('wb') as out, self.err_path.open('wb') as err:
            self.popen = subprocess.Popen(argv, env=env, stdout=out, stderr=err)

    def output(self) -> str:
        return self.out_path.read_text(errors='replace') + self.err_path.read_text(errors='replace')

    def wait_for_text(self, text: str, timeout: float) -> None:
        """Wait until ``text`` appears in the output; fail clearly on timeout or exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if self.popen.poll() is not None:
                msg = f'{self.name} exited ({self.popen.returncode}) before {text!r}:\n'
                raise AssertionError(msg + self.output())
            time.sleep(0.05)
        self.kill()
        msg = f'{self.name}: no {text!r} within {timeout} s:\n{self.output()}'
        raise AssertionError(msg)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` and wait for the exit; kill and fail if it does not exit in time."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        return self.wait(timeout)

    def wait(self, timeout: float) -> int:
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            msg = f'{self.name} did not exit within {timeout} s:\n{self.output()}'
            raise AssertionError(msg) from None

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait(timeout=5)


def start_recorder(
    bag: Path, env: dict[str, str], logdir: Path, *params: str, name: str = 'recorder'
) -> Proc:
    """Start the recorder in the graph's namespace and wait until it records."""
    argv = [sys.executable, '-m', 'flutter_recorder.recorder_node', '--ros-args']
    argv += ['-r', f'__ns:={NAMESPACE}', '-p', f'bag_path:={bag}']
    for param in params:
        argv += ['-p', param]
    proc = Proc(name, argv, env, logdir)
    proc.wait_for_text('recording', timeout=20)
    return proc


def publisher_argv(*args: str) -> list[str]:
    return [sys.executable, str(PUBLISHER), '--ros-args', '-r', f'__ns:={NAMESPACE}', '--', *args]


def run_publisher(
    env: dict[str, str], logdir: Path, *args: str, name: str = 'publisher', timeout: float = 30
) -> dict[str, Any]:
    """Run the test publisher to completion and return its report."""
    report = logdir / f'{name}.json'
    proc = Proc(name, publisher_argv(*args, '--report', str(report)), env, logdir)
    code = proc.wait(timeout)
    assert code == 0, f'{name} failed ({code}):\n{proc.output()}'
    return json.loads(report.read_text())
