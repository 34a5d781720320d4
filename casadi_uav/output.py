"""Writing result files: atomic writes, all-or-nothing result sets, checks of output paths.

* :func:`atomic_write_bytes` writes one file atomically and durably (a temporary file in the
  same folder, flushed and fsynced, renamed over the destination, the folder fsynced), with
  the mode the user's umask gives new files.
* :class:`ResultSet` writes the files of one result (a command's tables, solutions and
  figures) together or not at all: every file is staged as a hidden temporary file in its
  final folder and fsynced; only when all are staged are they renamed into place. A failure
  (a full disk, a folder where a file should go) or an interrupt before the renames removes
  the staged files and leaves the earlier files as they were, and :class:`ResultSetError`
  names the file that could not be written. SIGINT, SIGTERM and SIGHUP are held while a set
  is produced and written (:class:`casadi_uav.interrupts.HeldSignals`) and delivered once it
  is complete; a second one before the renames abandons the set. Files the set makes
  obsolete (the ``.failed`` copies of an earlier run) are removed by the same commit
  (:meth:`ResultSet.supersede`).
* :func:`path_inside` is the check of every path a set writes: it must resolve inside the
  set's folder (symbolic links of its folders resolved). :func:`safe_file_name` makes a
  name read from data (e.g. a method name in a solution file) a plain file name.
* :func:`check_output_folder` and :func:`check_output_file` check an output path before any
  work is done.

A set is all-or-nothing against errors and the three interrupt signals. SIGKILL or a power
cut during the renames (a few milliseconds) can leave a set mixed file by file (each file is
complete, old or new) and hidden ``.*.staged`` / ``.*.previous`` files, which can be deleted.
Only the standard library is used (no NumPy), so that any layer may write files.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re
import secrets
import tempfile
import threading
from collections.abc import Iterator
from typing import Any

from .interrupts import HeldSignals, Interrupted

__all__ = ["atomic_write_bytes", "atomic_write_text", "ResultSet", "ResultSetError",
           "ResultFolder", "OutputPathError", "path_inside", "safe_file_name",
           "check_output_folder", "check_output_file", "deferred_interrupt", "STAGED_SUFFIX",
           "PREVIOUS_SUFFIX", "FIGURE_FORMATS", "confine", "confined_to", "Journal", "journal",
           "current_journal"]

#: The formats every figure is written in (:func:`casadi_uav.plotting.save_figure`): a figure
#: ``base`` is the files ``base.png`` and ``base.pdf``.
FIGURE_FORMATS = ("png", "pdf")
#: Suffix of the hidden file a result set stages before renaming it into place.
STAGED_SUFFIX = ".staged"
#: Suffix of the hidden hard link that keeps a replaced file until its set is complete.
PREVIOUS_SUFFIX = ".previous"
#: Longest file name :func:`safe_file_name` returns (most file systems allow 255 bytes; the
#: staged files add a prefix and a suffix).
SAFE_NAME_LENGTH = 120

_UMASK_LOCK = threading.Lock()
_UNSAFE = re.compile(r"[^A-Za-z0-9._+=-]")


class OutputPathError(ValueError):
    """An output path that cannot be written: names the path and the reason."""


class ResultSetError(OSError):
    """A result set that could not be written; nothing of it was written.

    Attributes
    ----------
    path : str
        The file that could not be written.
    folder : str
        The set's folder, whose earlier files are unchanged.
    """

    def __init__(self, path: str, folder: str, reason: BaseException | str) -> None:
        errno = getattr(reason, "errno", None)
        text = reason if isinstance(reason, str) else (
            f"[Errno {errno}] {reason.strerror}" if errno and getattr(reason, "strerror", None)
            else f"{type(reason).__name__}: {reason}")
        super().__init__(errno, str(text))
        self.path, self.folder, self.reason = path, folder, text

    def __str__(self) -> str:
        return (f"could not write '{self.path}' ({self.reason}); nothing of this result set "
                f"was written, the files in '{self.folder}' are as before")


def _new_file_mode() -> int:
    """The mode ``open()`` gives a new file: 0o666 without the bits of the user's umask."""
    try:  # Linux: read the umask without changing it
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return 0o666 & ~mask


def _fsync_folder(folder: str) -> None:
    """fsync a folder, so that a rename in it survives a power cut (best effort)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a folder
        pass
    finally:
        os.close(fd)


def _write_durably(fd: int, data: bytes) -> None:
    """Write ``data`` to the open file ``fd``, flush and fsync it, and close it."""
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably: a result set of one file
    (:class:`ResultSet`).

    A hidden temporary file in the same folder is written, flushed and fsynced, given the
    mode of the user's umask (like any new file), renamed over ``path`` (``os.replace``), and
    the folder is fsynced. On any error (or an interrupt) the temporary file is removed and an
    existing ``path`` keeps its old content. The path guard applies (:func:`path_inside`, and
    the command's :func:`confine`). Several files that belong together go through one
    :class:`ResultSet` instead.

    Parameters
    ----------
    path : str or PathLike
        Destination; its folder is created if missing.
    data : bytes

    Raises
    ------
    ResultSetError
        The file could not be written (names it).
    OutputPathError
        ``path`` leaves the confined folder or passes through a symbolic link.
    """
    path = os.fspath(path)
    with ResultSet(os.path.dirname(os.path.abspath(path))) as files:
        files.add(path, data)


def atomic_write_text(path: str | os.PathLike, text: str, *, into: ResultSet | None = None
                      ) -> str:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write_bytes`), or stage it
    in the result set ``into``.

    Parameters
    ----------
    path : str or PathLike
        Destination; its folder is created if missing.
    text : str
        Content (UTF-8).
    into : ResultSet, optional
        Stage the file in this set (``path`` must lie inside its folder).

    Returns
    -------
    str
        ``path``.
    """
    if into is not None:
        return into.add(path, text.encode("utf-8"))
    atomic_write_bytes(path, text.encode("utf-8"))
    return os.fspath(path)


def safe_file_name(text: Any) -> str:
    """A plain file name made from ``text`` (e.g. a method name read from a file).

    Characters other than ASCII letters, digits and ``._+=-`` become ``_``; leading dots are
    removed (no hidden file, no ``..``); the result has at most :data:`SAFE_NAME_LENGTH`
    characters and is never empty. A registered method name (``joint-hd``) is unchanged.

    Parameters
    ----------
    text : object
        Converted with ``str``.

    Returns
    -------
    str
    """
    name = _UNSAFE.sub("_", str(text)).lstrip(".")[:SAFE_NAME_LENGTH]
    return name or "_"


def _first_link(base: str, target: str) -> str | None:
    """The first folder between ``base`` (excluded) and ``target``'s folder (included) that
    is a symbolic link, or None (``target`` absolute, lexically below ``base``)."""
    current = base
    for part in os.path.relpath(os.path.dirname(target), base).split(os.sep):
        if part in ("", "."):
            continue
        current = os.path.join(current, part)
        if os.path.islink(current):
            return current
    return None


def path_inside(folder: str | os.PathLike, path: str | os.PathLike) -> str:
    """The path guard of every write: ``path`` made absolute, after checking that it lies
    inside ``folder`` with no symbolic link on the way.

    ``folder`` itself may be a symbolic link (the user's choice of where results go); below
    it, no folder on the way to the file may be one (``F/point -> /elsewhere`` would put the
    file elsewhere, and ``F/point -> F/other`` would mix two results), and ``..`` may not
    leave a folder. The last component is kept as it is: a rename replaces a symbolic link
    there, it never writes through it. Relative paths are relative to the current folder,
    like any path.

    Parameters
    ----------
    folder : str or PathLike
        The folder the path must stay in (the command's ``--out``, or a result set's folder).
    path : str or PathLike
        The file to be written (or removed).

    Returns
    -------
    str
        The absolute path the file is written to.

    Raises
    ------
    OutputPathError
        ``path`` resolves outside ``folder``, passes through a symbolic link below it (named),
        or names no file (empty, ``.`` or ``..``).
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    if name in ("", ".", ".."):
        raise OutputPathError(f"'{path}' is not a file name")
    shown = os.fspath(folder)
    absolute = path if os.path.isabs(path) else os.path.join(os.getcwd(), path)
    lexical = os.path.normpath(absolute)
    base = os.path.realpath(folder)
    spelled = [b for b in (os.path.abspath(folder), base)
               if os.path.commonpath([b, lexical]) == b]
    for spelled_base in spelled[:1]:  # a link on the way, named (wherever it points)
        link = _first_link(spelled_base, lexical)
        if link is not None:
            raise OutputPathError(
                f"'{link}' is a symbolic link (to '{os.readlink(link)}') inside the output "
                f"folder '{shown}'; results are never written through links (remove it, or "
                "use another --out)")
    target = os.path.join(os.path.realpath(os.path.dirname(absolute)), name)
    if os.path.commonpath([base, target]) != base or target == base or not spelled:
        raise OutputPathError(f"'{path}' would be written outside the output folder "
                              f"'{shown}' (it resolves to '{target}')")
    # the path as spelled must name the place it resolves to ('..' through a link)
    expected = os.path.normpath(os.path.join(base, os.path.relpath(lexical, spelled[0])))
    if expected != target:
        raise OutputPathError(f"'{path}' does not resolve where it is spelled inside "
                              f"'{shown}' (it resolves to '{target}')")
    return target


# --------------------------------------------------------------------------- confinement
#: The folder every write of the running command must stay in (:func:`confine`).
_ROOT: contextvars.ContextVar[str | None] = contextvars.ContextVar("casadi_uav_root",
                                                                   default=None)
#: The result sets committed by the running command (:class:`Journal`).
_JOURNAL: contextvars.ContextVar[Journal | None] = contextvars.ContextVar(
    "casadi_uav_journal", default=None)


def confine(folder: str | os.PathLike | None) -> None:
    """Confine every later write of this command to ``folder`` (its ``--out``; None lifts
    it): each :class:`ResultSet` then checks its files against ``folder`` too
    (:func:`path_inside`: no symbolic link below it, nothing outside it), whatever folder the
    set itself was given (e.g. a Monte-Carlo study's point folder)."""
    _ROOT.set(None if folder is None else os.fspath(folder))


def confined_to() -> str | None:
    """The folder of :func:`confine`, or None."""
    return _ROOT.get()


class Journal:
    """What the running command has committed: one entry per result set.

    The line of an interrupted command is computed from it (:meth:`describe`), never
    assumed: "no result file was written or changed" only when nothing was committed.
    :func:`journal` makes one the current journal; every :meth:`ResultSet.commit` appends
    ``(folder, written, removed)`` to it.
    """

    def __init__(self) -> None:
        self.sets: list[tuple[str, list[str], list[str]]] = []

    def record(self, folder: str, written: list[str], removed: list[str]) -> None:
        """Append one committed set."""
        self.sets.append((folder, list(written), list(removed)))

    @property
    def written(self) -> list[str]:
        """Every path written, in commit order."""
        return [p for _, written, _ in self.sets for p in written]

    @property
    def removed(self) -> list[str]:
        """Every superseded path removed, in commit order."""
        return [p for _, _, removed in self.sets for p in removed]

    def describe(self) -> str:
        """What was committed, e.g. "2 result sets were completed first: 7 files written in
        'F'"; empty when nothing was."""
        written, removed = self.written, self.removed
        if not written and not removed:
            return ""
        folders = sorted({folder for folder, w, r in self.sets if w or r})
        where = f"'{folders[0]}'" if len(folders) == 1 else f"{len(folders)} folders"
        sets = len([1 for _, w, r in self.sets if w or r])
        head = ("the result set was completed first" if sets == 1 else
                f"{sets} result sets were completed first")
        text = f"{head}: {len(written)} file{'' if len(written) == 1 else 's'} written in {where}"
        if removed:
            text += f", {len(removed)} superseded file{'' if len(removed) == 1 else 's'} removed"
        return text


@contextlib.contextmanager
def journal() -> Iterator[Journal]:
    """Make a new :class:`Journal` (and no confinement) current for the block."""
    log = Journal()
    token, root = _JOURNAL.set(log), _ROOT.set(None)
    try:
        yield log
    finally:
        _JOURNAL.reset(token)
        _ROOT.reset(root)


def current_journal() -> Journal | None:
    """The current :class:`Journal` (:func:`journal`), or None."""
    return _JOURNAL.get()


class _SetAbandoned(Interrupted):
    """A second interrupt signal while a result set was produced: give it up."""


class ResultSet:
    """The files of one result, written together or not at all.

    Usage::

        with ResultSet(out) as files:
            write_json(os.path.join(out, "comparison.json"), table, into=files)
            plot_trajectories(scenario, solutions, os.path.join(out, "fig1"), into=files)
        print(files.written)          # every path, now in place

    :meth:`add` stages a file at once (a hidden temporary file next to its destination,
    written and fsynced, with the mode of the user's umask). When the block ends without an
    exception, :meth:`commit` renames every staged file into place (an existing file is kept
    as a hidden hard link until all renames succeeded; a failing rename puts the earlier
    files back) and fsyncs the folders. When the block raises, or a file cannot be staged,
    the staged files (and the folders the set created) are removed and the folder keeps its
    earlier files; a staging error becomes :class:`ResultSetError`, naming the file.
    :meth:`supersede` names files the set makes obsolete (e.g. the ``.failed`` copies of an
    earlier failed run): they are removed by the same commit, after every rename succeeded
    (and put back if a rename fails).

    While the block runs (rendering figures included) SIGINT, SIGTERM and SIGHUP are held:
    the first one is delivered when the set is complete, as an
    :class:`casadi_uav.interrupts.Interrupted` saying what was written; a second one before
    the renames abandons the set (staged files removed, the earlier files kept, the
    interrupt raised at once); during the renames every signal waits.

    Parameters
    ----------
    folder : str or PathLike
        Every file of the set must resolve inside this folder (:func:`path_inside`); it is
        created if missing.

    Attributes
    ----------
    folder : str
    written : list of str
        After a successful commit: the paths written, in the order they were added (as
        given to :meth:`add`).
    removed : list of str
        After a successful commit: the superseded files that existed and were removed (as
        given to :meth:`supersede`).
    """

    def __init__(self, folder: str | os.PathLike, *, root: str | os.PathLike | None = None
                 ) -> None:
        self.folder = os.fspath(folder)
        root = confined_to() if root is None else os.fspath(root)
        self.root = root
        if root is not None:  # the set's folder itself lies inside the command's --out
            path_inside(root, os.path.join(self.folder, ".set"))
        self.written: list[str] = []
        self.removed: list[str] = []
        self._staged: list[tuple[str, str, str]] = []  # (temporary, target, path as given)
        self._superseded: list[tuple[str, str]] = []  # (target, path as given)
        self._unless_written: list[tuple[str, str]] = []  # superseded unless staged
        self._targets: set[str] = set()
        self._created: list[str] = []  # folders made by this set, outermost first
        self._state = "open"
        self._closing = False
        self._staging = False
        self._abandon: int | None = None
        self._held: HeldSignals | None = None

    # ------------------------------------------------------------------ staging
    def _guard(self, path: str) -> str:
        """:func:`path_inside` of the set's folder and of the command's ``--out``."""
        target = path_inside(self.folder, path)
        if self.root is not None:
            path_inside(self.root, path)
        return target

    def _make_folder(self, folder: str) -> None:
        missing = []
        while not os.path.isdir(folder):
            missing.append(folder)
            parent = os.path.dirname(folder)
            if parent == folder:
                break
            folder = parent
        for path in reversed(missing):
            os.mkdir(path)
            self._created.append(path)

    def add(self, path: str | os.PathLike, data: bytes) -> str:
        """Stage ``data`` as the file ``path`` of the set.

        Parameters
        ----------
        path : str or PathLike
            Destination (absolute, or relative to the current folder); must resolve inside
            the set's folder.
        data : bytes

        Returns
        -------
        str
            ``path`` as given (where the file will be once the set is committed).

        Raises
        ------
        OutputPathError
            ``path`` lies outside the folder, or was added before.
        ResultSetError
            The file cannot be staged (full disk, a folder in its place, ...): the set is
            discarded.
        """
        if self._state != "open":
            raise RuntimeError(f"result set of '{self.folder}' is {self._state}")
        shown = os.fspath(path)
        target = self._guard(shown)
        if target in self._targets:
            raise OutputPathError(f"'{shown}' is written twice in one result set")
        self._superseded = [(t, p) for t, p in self._superseded if t != target]  # replaced
        # a second signal while a file is staged abandons the set only once the file is
        # recorded (else its staged file or folder could be left behind)
        self._staging = True
        try:
            if os.path.isdir(target) and not os.path.islink(target):
                raise IsADirectoryError(21, "a folder is in its place")
            parent = os.path.dirname(target)
            self._make_folder(parent)
            fd, tmp = tempfile.mkstemp(
                prefix=f".{os.path.basename(target)[:SAFE_NAME_LENGTH]}.",
                suffix=STAGED_SUFFIX, dir=parent)
            self._staged.append((tmp, target, shown))
            self._targets.add(target)
            _write_durably(fd, data)
            os.chmod(tmp, _new_file_mode())  # mkstemp creates 0600
        except OSError as exc:
            self.discard()
            raise ResultSetError(shown, self.folder, exc) from None
        finally:
            self._staging = False
        if self._abandon is not None:
            raise _SetAbandoned(self._abandon)
        return shown

    def supersede(self, path: str | os.PathLike) -> None:
        """Remove the file ``path`` when the set is committed (nothing if it does not exist).

        For files the set makes obsolete, e.g. the ``.failed`` copies of an earlier failed
        run: they go with the same commit, after all renames succeeded; if the commit fails,
        they stay. A folder at ``path`` is left alone.

        Parameters
        ----------
        path : str or PathLike
            Must resolve inside the set's folder (:func:`path_inside`), and must not be a
            file of the set.

        Raises
        ------
        OutputPathError
            ``path`` lies outside the folder, or is a file the set writes.
        """
        if self._state != "open":
            raise RuntimeError(f"result set of '{self.folder}' is {self._state}")
        shown = os.fspath(path)
        target = self._guard(shown)
        if target in self._targets:
            raise OutputPathError(f"'{shown}' is written by this result set; it cannot also "
                                  "be superseded")
        if all(target != t for t, _ in self._superseded):
            self._superseded.append((target, shown))

    def keep_only(self, paths: Any) -> None:
        """Supersede each of ``paths`` that the set does not write by the time it commits.

        For the files a command may write (its whole family of names, from the registry):
        what the set holds after its commit is what this run wrote, nothing of an earlier
        run's set (e.g. the solution of a method this run did not solve).

        Parameters
        ----------
        paths : iterable of str or PathLike
            Each must resolve inside the set's folder (:func:`path_inside`).
        """
        if self._state != "open":
            raise RuntimeError(f"result set of '{self.folder}' is {self._state}")
        for path in paths:
            shown = os.fspath(path)
            self._unless_written.append((self._guard(shown), shown))

    # ------------------------------------------------------------------ commit / discard
    def commit(self) -> list[str]:
        """Rename every staged file into place; return the paths (as given to :meth:`add`).

        Raises
        ------
        ResultSetError
            A rename failed: the files renamed so far are put back as they were, the staged
            ones removed.
        """
        if self._state != "open":
            raise RuntimeError(f"result set of '{self.folder}' is {self._state}")
        self._state = "committing"  # from here on, signals wait (no abandoning mid-way)
        for target, shown in self._unless_written:
            if target not in self._targets and all(target != t for t, _ in self._superseded):
                self._superseded.append((target, shown))
        self._unless_written = []
        done: list[tuple[str, str | None, bool]] = []  # (target, link to earlier file, existed)
        removed: list[str] = []
        current = None
        try:
            for tmp, target, shown in self._staged:
                current, previous = shown, None
                existed = os.path.lexists(target)
                if existed:
                    previous = os.path.join(os.path.dirname(target), f".{secrets.token_hex(6)}."
                                            f"{os.path.basename(target)[:SAFE_NAME_LENGTH]}"
                                            f"{PREVIOUS_SUFFIX}")
                    try:
                        os.link(target, previous, follow_symlinks=False)
                    except OSError:  # no hard links here: this file cannot be put back
                        previous = None
                try:
                    os.replace(tmp, target)
                except OSError:
                    if previous is not None:
                        with contextlib.suppress(OSError):
                            os.unlink(previous)
                    raise
                done.append((target, previous, existed))
            for target, shown in self._superseded:  # kept aside until the commit succeeded
                if not os.path.lexists(target) or (os.path.isdir(target)
                                                   and not os.path.islink(target)):
                    continue
                current = shown
                previous = os.path.join(os.path.dirname(target), f".{secrets.token_hex(6)}."
                                        f"{os.path.basename(target)[:SAFE_NAME_LENGTH]}"
                                        f"{PREVIOUS_SUFFIX}")
                os.replace(target, previous)
                done.append((target, previous, True))
                removed.append(shown)
        except OSError as exc:
            self._roll_back(done)
            self._state = "open"
            self.discard()
            raise ResultSetError(current or self.folder, self.folder, exc) from None
        for _, previous, _ in done:
            if previous is not None:
                with contextlib.suppress(OSError):
                    os.unlink(previous)
        for folder in sorted({os.path.dirname(t) for _, t, _ in self._staged}
                             | {os.path.dirname(t) for t, _ in self._superseded}):
            _fsync_folder(folder)
        for folder in self._created:
            _fsync_folder(os.path.dirname(folder))
        self.written = [shown for _, _, shown in self._staged]
        self.removed = removed
        self._staged, self._superseded = [], []
        self._state = "committed"
        log = current_journal()
        if log is not None:
            log.record(self.folder, self.written, self.removed)
        return list(self.written)

    @staticmethod
    def _roll_back(done: list[tuple[str, str | None, bool]]) -> None:
        """Undo the renames of a failed commit: earlier files back, new files removed (a
        replaced file without a hard link to it keeps its new content)."""
        for target, previous, existed in reversed(done):
            with contextlib.suppress(OSError):
                if previous is not None:
                    os.replace(previous, target)
                elif not existed:
                    os.unlink(target)

    def discard(self) -> None:
        """Remove the staged files and the folders the set created (if empty)."""
        if self._state == "committed":
            return
        for tmp, _, _ in self._staged:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        self._staged, self._created, self._superseded = [], [], []
        self._unless_written = []
        self._targets = set()
        self._state = "discarded"

    # ------------------------------------------------------------------ context manager
    def _on_signal(self, signum: int) -> None:
        if self._state == "open" and not self._closing and self._held is not None \
                and len(self._held.pending) >= 2:
            if self._staging:  # abandoned as soon as the file being staged is recorded
                self._abandon = signum
                return
            raise _SetAbandoned(signum)

    def __enter__(self) -> ResultSet:
        self._held = HeldSignals(on_signal=self._on_signal)
        self._held.__enter__()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        self._closing = True  # a signal from here on waits for the commit or the discard
        held = self._held
        try:
            if exc_type is None:
                self.commit()
                n = len(self.written)
                held.detail = (f"the result set was completed first: {n} file"
                               f"{'' if n == 1 else 's'} written in '{self.folder}'")
            else:
                self.discard()
        except BaseException:
            self.discard()
            held.release(deliver=False)
            raise
        if isinstance(exc, _SetAbandoned):
            held.release(deliver=False)
            signum = held.pending[0] if held.pending else exc.signum
            raise Interrupted(signum, "a second signal came while the results were being "
                              "written: nothing of this result set was written, the files in "
                              f"'{self.folder}' are as before") from None
        held.release(deliver=exc_type is None)
        return False


class ResultFolder:
    """The result-folder policy of every command, and the reader of what a folder holds.

    Policy (the one rule that ``solve``, ``compare``, ``sweep``, ``fly`` and the studies'
    tables follow): a result that is not complete never replaces a complete one -- it goes
    beside it with ``.failed`` in its names (:meth:`tag`); a complete result supersedes the
    ``.failed`` copies of earlier runs; and the set in the folder after a commit is what this
    run wrote, nothing else (:meth:`result_set` supersedes every name of the command's family
    that the run did not write, e.g. the solution of a method an earlier ``compare`` solved and
    this one did not). All of it happens in one commit (:class:`ResultSet`): the files appear
    and the superseded ones go together, or nothing changes.

    Reading (:meth:`read`): every file of the folder that one of the given readers claims
    (e.g. ``sweep.json``, ``solutions/*.json``), ``.failed`` copies left out, read through
    the path guard (no symbolic link, nothing outside the folder) and validated by its reader
    (files read back are untrusted data); one value per key, and all values that must agree
    (e.g. one scenario) agree.

    Parameters
    ----------
    folder : str or PathLike
    marker : str, optional
        The file (relative to ``folder``) whose presence means the folder holds a complete
        result (``comparison.json``, ``sweep.json``, a solution file).
    """

    #: Inserted before the extension of every file of a result that is not complete.
    FAILED = ".failed"

    def __init__(self, folder: str | os.PathLike, marker: str | None = None) -> None:
        self.folder = os.fspath(folder)
        self.marker = marker

    def holds_complete(self) -> bool:
        """True when the marker file of a complete result exists."""
        return self.marker is not None and os.path.isfile(os.path.join(self.folder,
                                                                       self.marker))

    def tag(self, complete: bool) -> str:
        """``""`` when the result goes in place (complete, or nothing complete to keep), else
        :attr:`FAILED` (written beside the complete result)."""
        return "" if complete or not self.holds_complete() else self.FAILED

    def result_set(self, family: Any, tag: str = "") -> ResultSet:
        """The :class:`ResultSet` of one run, with this folder's policy applied at its commit.

        Parameters
        ----------
        family : callable
            ``family(tag) -> iterable of paths``: every file the command may write with that
            tag (names from the registry only).
        tag : str
            :meth:`tag` of the run.

        Returns
        -------
        ResultSet
            Superseding, at its commit, every file of ``family(tag)`` it did not write, and
            when ``tag`` is ``""`` every file of ``family(FAILED)`` too.
        """
        files = ResultSet(self.folder)
        names = list(family(tag))
        if tag == "":
            names += list(family(self.FAILED))
        files.keep_only(names)
        return files

    def read(self, readers: Any, agree: Any = None) -> dict[str, Any]:
        """What the folder holds, read and validated.

        Parameters
        ----------
        readers : dict
            ``{pattern: reader}``: ``pattern`` a file name or ``folder/*.ext`` relative to
            the folder; ``reader(path) -> (key, value)`` validates the file (raises
            ``ValueError``/``OSError`` naming the field).
        agree : callable, optional
            ``agree(value) -> object``: every value read must give the same object (e.g. its
            scenario), else an error naming both files.

        Returns
        -------
        dict
            ``{key: value}``.

        Raises
        ------
        OutputPathError
            A file through a symbolic link or outside the folder.
        ValueError
            A reader's error, a key read twice, or values that disagree (each names the
            file).
        """
        out: dict[str, Any] = {}
        sources: dict[str, str] = {}
        first: tuple[Any, str] | None = None
        for pattern, reader in readers.items():
            sub, _, name = pattern.rpartition("/")
            where = os.path.join(self.folder, sub) if sub else self.folder
            if "*" in name:
                suffix = name.split("*", 1)[1]
                names = sorted(n for n in os.listdir(where) if n.endswith(suffix)
                               and not n.endswith(f"{self.FAILED}{suffix}")) \
                    if os.path.isdir(where) else []
            else:
                names = [name]
            for entry in names:
                path = os.path.join(where, entry)
                if not os.path.lexists(path):
                    continue
                if os.path.islink(path):
                    raise OutputPathError(f"'{path}' is a symbolic link; results are read "
                                          "from the folder's own files only")
                path_inside(self.folder, path)
                if not os.path.isfile(path):
                    continue
                key, value = reader(path)
                if key in out:
                    raise ValueError(f"{path}: {key} is also the result of {sources[key]}")
                if agree is not None:
                    mark = agree(value)
                    if first is None:
                        first = (mark, path)
                    elif mark != first[0]:
                        raise ValueError(f"{path}: field 'scenario' differs from that of "
                                         f"{first[1]} (one folder holds the results of one "
                                         "scenario)")
                out[key], sources[key] = value, path
        return out


def check_output_folder(path: str | os.PathLike, files: Any = ()) -> str:
    """Make sure result files can be written in folder ``path``, before any work is done.

    Creates the folder (and its parents) if missing and writes and removes a probe file in
    it, so a read-only folder or file system, a missing permission or a path under a regular
    file is found at once (``os.access`` is not enough: it says yes to root and to some
    read-only places).

    Parameters
    ----------
    path : str or PathLike
        Must not be empty.
    files : iterable of str, optional
        Names (relative to ``path``) of files the command will write; each must lie inside
        the folder and must not be a folder.

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    OutputPathError
        Naming the path and the reason.
    """
    path = os.fspath(path)
    if not path:
        raise OutputPathError("an empty path names no folder")
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputPathError(f"'{path}' exists and is not a folder")
    ancestor = os.path.abspath(path)
    while not os.path.exists(ancestor) and os.path.dirname(ancestor) != ancestor:
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        raise OutputPathError(f"'{path}' would be inside '{ancestor}', which is a file, not a "
                              "folder")
    try:
        os.makedirs(path, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(f"cannot write in '{path}' ({exc.strerror or exc})") from None
    for name in files:
        target = path_inside(path, os.path.join(path, name))
        if os.path.isdir(target) and not os.path.islink(target):
            raise OutputPathError(f"'{os.path.join(path, name)}' is a folder, but a file is "
                                  "expected there")
    return path


def check_output_file(path: str | os.PathLike) -> str:
    """Make sure a result file can be written at ``path`` (see :func:`check_output_folder`).

    A symbolic link is refused: writing through it would put the file elsewhere (possibly
    outside the folder asked for), and replacing it would break the link; give the file
    itself.

    Raises
    ------
    OutputPathError
        ``path`` is empty, a folder or a symbolic link, or its folder cannot be created or
        written in.
    """
    path = os.fspath(path)
    if not path:
        raise OutputPathError("an empty path names no file")
    if os.path.islink(path):
        raise OutputPathError(f"'{path}' is a symbolic link (to '{os.readlink(path)}'); give "
                              "the file itself, or another name")
    if os.path.isdir(path):
        raise OutputPathError(f"'{path}' is a folder, but a file is expected")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise OutputPathError(f"'{path}' would be inside '{folder}', which is a file, not a "
                              "folder")
    check_output_folder(folder)
    return path


@contextlib.contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP until the block ends, then deliver the first one
    (:class:`casadi_uav.interrupts.HeldSignals`; a Ctrl-C becomes a ``KeyboardInterrupt``).

    Kept for writers of one file at a time; files that belong together go through a
    :class:`ResultSet`, which also holds the signals.
    """
    with HeldSignals(detail="the files being written were completed first"):
        yield
