"""Run one ``casadi-uav solve`` as its own process: whole-process wall time and peak memory.

Also :func:`machine_info`, the machine record every study's JSON carries.

The scale and joint-vs-SCA studies (``scale.py``, ``joint_vs_sca.py``) time what a user
waits for, the command from start to exit, and read the peak resident memory of that process
alone (``os.wait4``), so one method's memory never hides in another's.
"""

from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

#: Environment of every timed process: one thread per BLAS, no window.
CHILD_ENV = {"OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def package_commit() -> str | None:
    """Commit of the casadi_uav imported (it may come from another worktree via PYTHONPATH),
    or None outside a git checkout."""
    import casadi_uav

    folder = os.path.dirname(os.path.dirname(os.path.abspath(casadi_uav.__file__)))
    try:
        return subprocess.run(["git", "-C", folder, "rev-parse", "--short=10", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def machine_info() -> dict:
    """The machine a study ran on: platform, processor, logical CPUs, Python version."""
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": sys.version.split()[0]}


def _limit_memory(limit_mb: float | None):
    """preexec_fn of the child: cap its address space (MemoryError beyond it)."""
    if limit_mb is None:
        return None

    def apply() -> None:
        import resource

        limit = int(limit_mb * 1024 * 1024)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


def run_solve(method: str, K: int, M: int, N: int, seed: int, timeout: float,
              extra: list[str] | None = None, memory_limit_mb: float | None = None) -> dict:
    """Solve one generated scenario with the CLI in a fresh process.

    Parameters
    ----------
    method : str
        A method of ``casadi_uav.METHODS``.
    K, M, N, seed : int
        The scenario ``Scenario.generate(seed, K=K, M=M, N=N)``.
    timeout : float
        Wall-time limit, s; the process is killed at the limit (``timed_out``).
    extra : list of str, optional
        Further CLI arguments.
    memory_limit_mb : float, optional
        Address-space limit of the process, MiB (``out_of_memory`` when it is hit).

    Returns
    -------
    dict
        ``wall`` (s, process start to exit), ``cpu`` (s, user + system time of that process:
        what the wall time would be on an idle machine, the solve being single-threaded),
        ``peak_rss_mb`` (MiB, that process), ``exit``
        (exit status, None when killed), ``timed_out``, ``out_of_memory`` (the process
        reported a MemoryError or std::bad_alloc), and from the solution file (when
        written): ``energy`` (J), ``status``, ``feasible``, ``iterations``, ``build_time`` and
        ``solve_time`` (s), ``outer_iterations`` (SCA), ``stopped_by`` and ``reseeds`` (joint
        NLP: how IPOPT's last call ended, how many times collapsed beams were re-seeded),
        ``history`` timings (SCA: per conic solve, ``wall_time``, ``compile_time``,
        ``solver_time``, s).
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "solution.json")
        cmd = [sys.executable, "-m", "casadi_uav", "solve", "--method", method,
               "--K", str(K), "--M", str(M), "--N", str(N), "--seed", str(seed),
               "--no-progress", "--no-diagnose", "--out", out, *(extra or [])]
        env = dict(os.environ, **CHILD_ENV)
        start = time.perf_counter()
        err = open(os.path.join(tmp, "stderr.txt"), "w+b")  # a file: a pipe could fill up
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env,
                                start_new_session=True,
                                preexec_fn=_limit_memory(memory_limit_mb))
        timed_out = False
        deadline = start + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                timed_out = True
                os.killpg(proc.pid, signal.SIGKILL)
                pid, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.01)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        stderr = err.read().decode(errors="replace")
        err.close()
        row = {"method": method, "K": K, "M": M, "N": N, "seed": seed, "wall": wall,
               "cpu": usage.ru_utime + usage.ru_stime,
               "peak_rss_mb": usage.ru_maxrss / 1024.0,
               "exit": None if timed_out else proc.returncode, "timed_out": timed_out,
               "out_of_memory": "MemoryError" in stderr or "std::bad_alloc" in stderr}
        if not timed_out and os.path.exists(out):
            with open(out, encoding="utf-8") as fh:
                sol = json.load(fh)
            info = sol.get("info", {})
            row.update(energy=sol["energy"], status=sol["status"], feasible=sol["feasible"],
                       iterations=sol["iterations"], build_time=sol["build_time"],
                       solve_time=sol["solve_time"],
                       outer_iterations=info.get("outer_iterations"),
                       stopped_by=info.get("stopped_by"))
            if isinstance(info.get("reseeds"), list):
                row["reseeds"] = len(info["reseeds"])
            if "history" in info:
                row["history"] = [{k: e.get(k) for k in ("loop", "wall_time", "compile_time",
                                                         "solver_time")}
                                  for e in info["history"]]
        elif not timed_out:
            row["stderr"] = stderr[-2000:]
        return row
