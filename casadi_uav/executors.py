"""Where the tasks of a study run: in this process, in worker processes, or on a Dask cluster.

An :class:`Executor` runs ``fn(task)`` for every task of a list and calls ``on_result(result)``
in this process as each one ends (in the order they end). Tasks and results are plain
picklable values (never CasADi objects, which do not pickle). Three kinds:

* :class:`SerialExecutor` -- one after the other, in this process;
* :class:`ProcessExecutor` -- worker processes ('spawn' context) that this object starts and
  owns: each worker is a :class:`multiprocessing.Process` with its own pipe, so this module
  holds every handle it needs to stop one (no queue, no manager thread, no semaphore, nothing
  of the standard pools' internals). Workers ignore Ctrl-C outside a solve (the parent
  decides; a solve that is running when it comes stops and raises, see
  :mod:`casadi_uav.joint.solver`) and exit on their own when the parent process dies (a
  watchdog thread polls ``os.getppid()``). Multiprocessing's resource tracker, which the
  'spawn' workers need, is started with SIGHUP blocked, so that a terminal's hang-up (to the
  whole process group) does not kill it. The workers stay up between calls of
  :meth:`~Executor.run` (a study of many points pays their start-up once) until
  :meth:`~Executor.close`;
* :class:`DaskExecutor` -- a Dask distributed scheduler (the optional dependency
  ``distributed``), reached within :data:`SCHEDULER_TIMEOUT` or refused with
  :class:`SchedulerUnreachable` when the executor is made, before any work is done.

On Ctrl-C (or any error) during :meth:`~Executor.run`, the pending tasks are cancelled, the
results that arrived meanwhile are still handed to ``on_result``, the workers are stopped
(SIGTERM, then SIGKILL after :data:`TERMINATE_GRACE`), and the exception is raised again. While
it cleans up, a further Ctrl-C is ignored (one is enough to stop; a second must not interrupt
the clean-up half-way).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.connection
import os
import pickle
import signal
import socket
import threading
import time
import traceback
import urllib.parse
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing import resource_tracker
from typing import Any

from .interrupts import HeldSignals, Interrupted

__all__ = ["Executor", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "open_executor",
           "SchedulerUnreachable", "WorkerError", "interrupts_ignored", "SCHEDULER_TIMEOUT"]

#: Seconds between two checks of a worker process that its parent is still alive.
WATCHDOG_PERIOD = 0.5
#: Seconds the worker processes get to exit after SIGTERM before they are killed.
TERMINATE_GRACE = 2.0
#: Seconds between two looks at a signal while the workers exit (:meth:`ProcessExecutor.close`).
_CLOSE_POLL = 0.02
#: Seconds within which a Dask scheduler must answer when the executor is made.
SCHEDULER_TIMEOUT = 3.0
#: Schemes of Dask scheduler addresses that run over TCP (probed with a plain connection
#: first, so that a closed port is refused at once).
_TCP_SCHEMES = ("tcp", "tls", "ws", "wss")

TaskFn = Callable[[Any], Any]
ResultFn = Callable[[Any], None]


class SchedulerUnreachable(ValueError):
    """A Dask scheduler address that cannot be used: malformed, or nothing answers there."""


class WorkerError(RuntimeError):
    """A task raised in a worker process, or a worker process died while running one."""


@contextlib.contextmanager
def interrupts_ignored() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP during a clean-up block (main thread only).

    For the clean-up after an interrupt or an error: a signal during the block does not leave
    it half done, and it is not lost either. When the block ends normally, the first signal
    is delivered (:class:`casadi_uav.interrupts.HeldSignals`: an
    :class:`~casadi_uav.interrupts.Interrupted`). When it ends with a
    ``KeyboardInterrupt`` (the first interrupt, being cleaned up after), a further signal is
    dropped: one is enough to stop. When it ends with another error (a worker that raised),
    a signal that came meanwhile wins: :class:`~casadi_uav.interrupts.Interrupted` is raised
    instead, so the command reports the interrupt it got.
    """
    held = HeldSignals()
    held.__enter__()
    try:
        yield
    except KeyboardInterrupt:
        held.release(deliver=False)
        raise
    except BaseException as exc:
        held.release(deliver=False)
        if held.pending:
            raise Interrupted(held.pending[0]) from exc
        raise
    held.release(deliver=True)


class Executor:
    """Runs tasks; see the module docstring. Use as a context manager (closes on exit)."""

    def run(self, fn: TaskFn, tasks: Sequence[Any], on_result: ResultFn) -> None:
        """Run ``fn(task)`` for every task; call ``on_result(result)`` here as each ends.

        Parameters
        ----------
        fn : callable
            A module-level function (it is pickled by reference for other processes).
        tasks : sequence
            Picklable task values.
        on_result : callable
            Called in this process with each result, in the order the tasks end.

        Raises
        ------
        KeyboardInterrupt
            Ctrl-C here, or in a worker's solve: pending tasks cancelled, results that
            arrived meanwhile handed to ``on_result``, workers stopped.
        WorkerError
            A task raised in a worker process, or a worker died.
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers or the connection (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Every task in this process, one after the other."""

    def run(self, fn: TaskFn, tasks: Sequence[Any], on_result: ResultFn) -> None:
        for task in tasks:
            on_result(fn(task))


# --------------------------------------------------------------------------- processes
def _watch_parent(parent_pid: int) -> None:
    """Worker thread: exit the worker process as soon as its parent is gone (SIGKILL of the
    parent leaves no orphans; a new parent, init or a subreaper, has another pid)."""
    while True:
        time.sleep(WATCHDOG_PERIOD)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_main(conn: multiprocessing.connection.Connection, parent_pid: int) -> None:
    """Body of a worker process: run the tasks sent on ``conn`` until None or end of file.

    Replies ``("ok", result)``, ``("interrupted", None)`` (Ctrl-C during the task) or
    ``("error", traceback text)``.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watchdog",
                     daemon=True).start()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        fn, task = message
        try:
            reply: tuple[str, Any] = ("ok", fn(task))
        except KeyboardInterrupt:
            reply = ("interrupted", None)
        except BaseException as exc:  # reported to the parent, which decides
            reply = ("error", "".join(traceback.format_exception(exc)))
        try:
            try:
                conn.send(reply)
            except (pickle.PicklingError, TypeError, AttributeError) as exc:
                conn.send(("error", f"the result does not pickle: {type(exc).__name__}: {exc}"))
        except (OSError, ValueError):  # the parent is gone
            return


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (the 'spawn' workers need it) with SIGHUP
    blocked in it; it blocks SIGINT and SIGTERM itself. A terminal that hangs up signals the
    whole process group (the command treats SIGHUP as Ctrl-C): the tracker must survive it,
    or it is relaunched with a warning and tracebacks about leaked semaphores. Main thread
    only (elsewhere the tracker starts as multiprocessing starts it)."""
    if not hasattr(signal, "SIGHUP") or threading.current_thread() is not threading.main_thread():
        return
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP})
    try:
        resource_tracker.ensure_running()  # the tracker inherits the signal mask
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


class _Worker:
    """One worker process and the parent's end of its pipe."""

    def __init__(self, context: Any, parent_pid: int, index: int) -> None:
        self.conn, child = context.Pipe(duplex=True)
        self.process = context.Process(target=_worker_main, args=(child, parent_pid),
                                       name=f"casadi-uav-worker-{index}", daemon=True)
        self.process.start()
        child.close()
        self.task: int | None = None  # index of the task it runs

    def describe(self) -> str:
        return f"worker process {self.process.pid}"


class ProcessExecutor(Executor):
    """Tasks in worker processes this object starts and owns (module docstring).

    Parameters
    ----------
    workers : int, optional
        Largest number of worker processes (default ``os.cpu_count()``); a call of
        :meth:`run` starts at most as many as it has tasks, and a single task with no worker
        running yet is run in this process.
    """

    def __init__(self, workers: int | None = None) -> None:
        size = workers if workers is not None else (os.cpu_count() or 1)
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"workers = {workers!r} must be an integer >= 1")
        self.size = size
        self._context = mp.get_context("spawn")
        self._workers: list[_Worker] = []
        self._closed = False

    @property
    def pids(self) -> list[int]:
        """Process ids of the running workers."""
        return [w.process.pid for w in self._workers if w.process.pid is not None]

    def _grow(self, n: int) -> None:
        if len(self._workers) < min(n, self.size):
            _start_resource_tracker()
        while len(self._workers) < min(n, self.size):
            self._workers.append(_Worker(self._context, os.getpid(), len(self._workers)))

    def run(self, fn: TaskFn, tasks: Sequence[Any], on_result: ResultFn) -> None:
        if self._closed:
            raise RuntimeError("this ProcessExecutor is closed")
        tasks = list(tasks)
        if not tasks:
            return
        if len(tasks) == 1 and not self._workers:
            SerialExecutor().run(fn, tasks, on_result)
            return
        pending = deque(range(len(tasks)))
        busy: dict[Any, _Worker] = {}  # the pipe and the sentinel of each busy worker
        try:
            self._grow(len(tasks))
            for worker in self._workers:
                if pending:
                    self._assign(worker, fn, tasks, pending.popleft(), busy)
            while busy:
                for ready in multiprocessing.connection.wait(list(busy)):
                    worker = busy.get(ready)
                    if worker is None or worker.task is None:
                        continue  # both its pipe and its sentinel were ready
                    status, value = self._reply(worker)
                    self._release(worker, busy)
                    if status == "interrupted":
                        raise KeyboardInterrupt
                    if status == "error":
                        raise WorkerError(value)
                    on_result(value)
                    if pending:
                        self._assign(worker, fn, tasks, pending.popleft(), busy)
        except BaseException:
            with interrupts_ignored():
                try:
                    self._collect_finished(busy, on_result)
                finally:
                    self._stop()
            raise

    def _assign(self, worker: _Worker, fn: TaskFn, tasks: list, index: int,
                busy: dict) -> None:
        worker.task = index
        busy[worker.conn] = worker
        busy[worker.process.sentinel] = worker
        worker.conn.send((fn, tasks[index]))

    @staticmethod
    def _release(worker: _Worker, busy: dict) -> None:
        worker.task = None
        busy.pop(worker.conn, None)
        busy.pop(worker.process.sentinel, None)

    @staticmethod
    def _reply(worker: _Worker) -> tuple[str, Any]:
        """The worker's reply, or an error reply when it died without one."""
        try:
            if worker.conn.poll():
                return worker.conn.recv()
        except (EOFError, OSError):
            pass
        worker.process.join(TERMINATE_GRACE)
        return ("error", f"{worker.describe()} died (exit code {worker.process.exitcode}) "
                "while running a task")

    def _collect_finished(self, busy: dict, on_result: ResultFn) -> None:
        """Hand the results that arrived before the stop to ``on_result``."""
        for worker in {id(w): w for w in busy.values()}.values():
            try:
                if worker.conn.poll():
                    status, value = worker.conn.recv()
                    if status == "ok":
                        on_result(value)
            except (EOFError, OSError):
                continue

    def _stop(self) -> None:
        """Stop every worker now: SIGTERM, then SIGKILL after the grace; close the pipes."""
        self._closed = True
        for worker in self._workers:
            if worker.process.is_alive():
                worker.process.terminate()
        deadline = time.monotonic() + TERMINATE_GRACE
        for worker in self._workers:
            worker.process.join(max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join(1.0)
            worker.conn.close()
        self._workers = []

    def close(self) -> None:
        """Ask the idle workers to exit, then stop what is still running (idempotent).

        A signal (SIGINT, SIGTERM, SIGHUP) while the workers exit is not dropped: the workers
        are stopped at once (SIGTERM) and the signal is then delivered
        (:class:`~casadi_uav.interrupts.Interrupted`), so the command reports it.
        """
        if self._closed:
            return
        hurry: list[int] = []
        held = HeldSignals(on_signal=hurry.append)
        with held:
            for worker in self._workers:
                with contextlib.suppress(OSError, ValueError):
                    worker.conn.send(None)
            deadline = time.monotonic() + TERMINATE_GRACE
            for worker in self._workers:
                while not hurry and worker.process.is_alive() \
                        and time.monotonic() < deadline:
                    worker.process.join(min(_CLOSE_POLL, max(0.0, deadline - time.monotonic())))
            self._stop()


# --------------------------------------------------------------------------- Dask
def _probe(address: str, timeout: float) -> None:
    """Open and close a plain TCP connection to a scheduler address (tcp, tls, ws, wss)."""
    parsed = urllib.parse.urlsplit(address)
    if parsed.scheme not in _TCP_SCHEMES:
        return
    try:
        host, port = parsed.hostname, parsed.port
    except ValueError as exc:
        raise SchedulerUnreachable(f"'{address}' is not a scheduler address ({exc})") from None
    if not host or port is None:
        raise SchedulerUnreachable(f"'{address}' is not a scheduler address like "
                                   "tcp://127.0.0.1:8786")
    started = time.monotonic()
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise SchedulerUnreachable(f"nothing answers at '{address}' "
                                   f"({exc.strerror or type(exc).__name__})") from None
    with sock:
        if parsed.scheme != "tcp":  # TLS and websockets speak only after the client
            return
        # A Dask scheduler sends its handshake as soon as it accepts a connection; a
        # listener that accepts and stays silent is not one (it would keep the client
        # waiting far beyond the timeout).
        try:
            sock.settimeout(max(0.05, timeout - (time.monotonic() - started)))
            first = sock.recv(1)
        except OSError as exc:  # socket.timeout included
            raise SchedulerUnreachable(
                f"'{address}' accepted the connection but sent no Dask handshake within "
                f"{timeout:g} s ({exc.strerror or type(exc).__name__}): not a Dask "
                "scheduler") from None
        if not first:
            raise SchedulerUnreachable(f"'{address}' closed the connection without a Dask "
                                       "handshake: not a Dask scheduler")


class DaskExecutor(Executor):
    """Tasks on a Dask distributed cluster.

    Parameters
    ----------
    scheduler : str or distributed.Client
        A scheduler address (``"tcp://host:port"``): a client is connected now, within
        ``timeout``, and closed by :meth:`close`; or a connected ``distributed.Client``
        (used, not closed).
    timeout : float
        Seconds within which the scheduler must answer, s.

    Raises
    ------
    SchedulerUnreachable
        A malformed address, or no scheduler answering there within ``timeout``.
    """

    def __init__(self, scheduler: Any, *, timeout: float = SCHEDULER_TIMEOUT) -> None:
        self._own = isinstance(scheduler, str)
        started = time.monotonic()
        if self._own:  # the address first: a silent listener is refused without Dask
            _probe(scheduler, timeout)
        # Dask is an optional dependency (extra "dask"): imported only when a scheduler is
        # given.
        try:
            from distributed import Client
        except ImportError:
            raise SchedulerUnreachable("a Dask scheduler needs the optional dependency "
                                       "distributed (pip install 'casadi_uav[dask]')") from None
        if not self._own:
            self.client = scheduler
            return
        timeout = max(0.1, timeout - (time.monotonic() - started))  # one budget for both

        class _Client(Client):
            # A client whose connection failed would otherwise close itself when collected,
            # waiting seconds and printing "Exception ignored"; this one is closed explicitly
            # (close()), or was never connected.
            def __del__(self) -> None:
                pass

        try:
            self.client = _Client(scheduler, timeout=timeout, set_as_default=False)
        except Exception as exc:  # every way a connection fails (distributed has many)
            raise SchedulerUnreachable(f"cannot use the Dask scheduler '{scheduler}' "
                                       f"({type(exc).__name__}: {exc})") from None

    def run(self, fn: TaskFn, tasks: Sequence[Any], on_result: ResultFn) -> None:
        from distributed import as_completed

        futures = []
        try:
            futures = [self.client.submit(fn, task, pure=False) for task in tasks]
            for future in as_completed(futures, loop=self.client.loop):
                on_result(future.result())
        except BaseException:
            if futures:  # Ctrl-C or an error: the pending tasks are not run
                with interrupts_ignored():
                    self.client.cancel(futures)
            raise

    def close(self) -> None:
        if self._own and self.client is not None:
            with interrupts_ignored():
                self.client.close()
            self.client = None


def open_executor(*, parallel: bool = True, workers: int | None = None,
                  scheduler: Any = None) -> Executor:
    """The executor a study asks for.

    Parameters
    ----------
    parallel : bool
        False: :class:`SerialExecutor`.
    workers : int, optional
        Worker processes of a :class:`ProcessExecutor` (default ``os.cpu_count()``; 1 means
        serial).
    scheduler : str or distributed.Client, optional
        A Dask scheduler: :class:`DaskExecutor` (connected now).

    Returns
    -------
    Executor

    Raises
    ------
    SchedulerUnreachable
        ``scheduler`` cannot be reached.
    """
    if scheduler is not None:
        return DaskExecutor(scheduler)
    if parallel and (workers is None or workers > 1):
        return ProcessExecutor(workers)
    return SerialExecutor()
