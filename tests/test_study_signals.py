"""Studies under real signals (issue 21, item 6 and the resource-tracker warning).

The commands run as subprocesses (``python -m casadi_uav``) in their own process group, as a
terminal's job, and get real signals: a double Ctrl-C (two SIGINTs to the group 20-300 ms
apart) during a parallel ``montecarlo`` and a ``duplex``, and SIGTERM / SIGKILL of the parent.
"""

from __future__ import annotations

import glob
import os
import random
import re
import signal
import subprocess
import sys
import time

import pytest

from casadi_uav.cli import EXIT_INTERRUPTED

MODULE = [sys.executable, "-m", "casadi_uav"]
#: Seconds a subprocess may take to write its first draw.
STARTUP_TIMEOUT = 60.0
#: Seconds within which an interrupted or killed study must be gone (workers included).
EXIT_TIMEOUT = 30.0
#: Tries of the double Ctrl-C per command (the delays are seeded: the same every run).
TRIES = 4
KEPT = re.compile(r"^interrupted: (\d+) finished draw\(s\) kept in ")
TERMINATED = re.compile(r"^terminated \(SIGTERM\): (\d+) finished draw\(s\) kept in <out>")
MONTECARLO = ["montecarlo", "--N", "16", "--methods", "joint,benchmark1", "--n-seeds", "400",
              "--workers", "2", "--no-progress"]
DUPLEX = ["duplex", "--N", "4", "--n-seeds", "6", "--harvesters", "linear", "--kappas",
          "0.005", "--workers", "2", "--no-progress"]


def finished_draws(out: str) -> int:
    """Finished draw files under ``out`` (a duplex study has one folder per point)."""
    return len([p for p in glob.glob(os.path.join(out, "**", "draw_*.json"), recursive=True)
                if not p.endswith(".failed.json")])


def wait_for_draws(out: str, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not finished_draws(out):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no draw was finished in time"
        time.sleep(0.02)


def start(argv: list[str], out) -> subprocess.Popen:
    return subprocess.Popen(MODULE + argv + ["--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)


@pytest.mark.slow
@pytest.mark.parametrize("argv", [MONTECARLO, DUPLEX], ids=["montecarlo", "duplex"])
def test_double_ctrl_c_exits_130_once_with_the_count_on_disk(argv, tmp_path):
    rng = random.Random(21)
    for attempt in range(TRIES):
        out = str(tmp_path / f"run{attempt}")
        proc = start(argv, out)
        wait_for_draws(out, proc)
        time.sleep(rng.uniform(0.0, 0.4))
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(rng.uniform(0.02, 0.3))
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:  # already gone
            pass
        _, err = proc.communicate(timeout=EXIT_TIMEOUT)
        err = err.decode()
        assert proc.returncode == EXIT_INTERRUPTED, (attempt, err)
        assert "Traceback" not in err and "Exception ignored" not in err, err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1, err
        match = KEPT.match(lines[0])
        assert match, err
        assert int(match.group(1)) == finished_draws(out), (attempt, err)


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (Linux /proc)."""
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(entry))
    return kids


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("argv", [MONTECARLO, DUPLEX], ids=["montecarlo", "duplex"])
def test_no_leaked_semaphore_warning_after_the_parent_is_signalled(argv, sig, tmp_path):
    out = str(tmp_path / "run")
    proc = start(argv, out)
    wait_for_draws(out, proc)
    children = _children(proc.pid)
    assert len(children) >= 3  # two workers and the resource tracker
    proc.send_signal(sig)
    # stderr closes when the parent, the workers and the resource tracker have all exited
    # (they share it); the tracker prints its warnings there before it exits.
    _, err = proc.communicate(timeout=EXIT_TIMEOUT)
    # the study's folder is named after this test ("test_no_leaked_semaphore_warni..."): the
    # one line of a SIGTERM names it, so it is taken out before the warnings are looked for
    err = err.decode().replace(out, "<out>")
    assert "leaked" not in err and "resource_tracker" not in err, err
    if sig == signal.SIGTERM:
        assert proc.returncode == 143, err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and TERMINATED.match(lines[0]), err
        assert int(TERMINATED.match(lines[0]).group(1)) == finished_draws(out), err
    else:
        assert proc.returncode == -signal.SIGKILL and err == "", err
