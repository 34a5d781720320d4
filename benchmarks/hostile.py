"""A hostile run of every command (issue 26): what a user who tries to break the CLI does.

Five kinds of case, each against every command of ``casadi-uav`` (solve, compare, sweep,
figures, montecarlo, duplex, fly, fly-study), paper size at small N (N = 3, 2-4 seeds), so a
run takes seconds:

signal
    SIGTERM / SIGINT / SIGHUP at the instant a chosen file of the command changes (its
    hidden staged copy appears, or the file itself is replaced; polled every millisecond by
    ``tests/test_reliability_iv.py``'s helpers), the folder holding a previous complete run
    with other options. After the exit: status 128 + signum (130 for SIGINT); the result set
    entirely the earlier one or entirely the new one (each file judged by its inode and bytes
    against the copy of the earlier run, the new set's names against a reference run of the
    new options); no staged leftovers; the one printed line true to the folder ("no result
    file was written or changed" only when nothing changed; a count of kept draws or flights
    equal to the files on disk; "completed first" only when the new set is in place); nothing
    written outside ``--out``. Each command is also run to completion over the earlier set:
    it must leave the reference run's names, nothing of the earlier run.
full-disk
    The earlier run on a small tmpfs (``mount -t tmpfs``; skipped with a note when this
    machine cannot mount), the file system filled to a few KiB free, the new command run:
    exit 1, one line naming the file and "No space left on device", the set the earlier one.
forged
    A solution file, a draw file, a flight file and a sweep row edited to claim something
    false (another method's decision, a certified verdict and diagnosis, a timing, fallback
    counts): refused (exit 2 naming the file) or recomputed, never reported as it is.
links
    A symbolic link below ``--out`` to a folder outside it, where the command writes a folder
    (exit 2, nothing outside) or a file (replaced or refused, nothing written through it).
bounds
    Every count option of every command (``cli_types.OPTION_BOUNDS``, found in the parser) at
    10^9 and at its bound + 1: exit 2 within 3 s naming the option and the bound, peak memory
    below 1 GiB.

Every case is one row (command, kind, detail, expected, observed, held); the summary counts
held / failed per kind. ``--quick`` runs one signal per target instead of three.

Usage::

    python benchmarks/hostile.py [--quick] [--out DIR]     # DIR/hostile.json

Results of the last full run: README, "Reliability", and benchmarks/hostile.json.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

from processes import machine_info  # noqa: E402
from test_reliability import fill, leftovers  # noqa: E402
from test_reliability_iv import changed, file_key, staged  # noqa: E402

from casadi_uav.cli import build_parser  # noqa: E402
from casadi_uav.cli_types import OPTION_BOUNDS  # noqa: E402

MODULE = [sys.executable, "-m", "casadi_uav"]
ENV = {**os.environ, "PYTHONPATH": ROOT, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
#: Address space of every process launched, bytes.
MEMORY_LIMIT = 6 * 2**30
#: Seconds a command may take to reach its watched file, and to exit after its signal.
RUN_TIMEOUT, EXIT_TIMEOUT = 300.0, 60.0
#: A too-large count option must be refused within this many seconds, below this memory.
BOUND_SECONDS, BOUND_RSS = 3.0, 2**30
POLL = 0.001
SIGNALS = {signal.SIGTERM: ("terminated (SIGTERM)", 143), signal.SIGINT: ("interrupted", 130),
           signal.SIGHUP: ("hung up (SIGHUP)", 129)}
NOTHING = "no result file was written or changed"


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def start(argv: list[str], cwd: str) -> subprocess.Popen:
    return subprocess.Popen(MODULE + argv, cwd=cwd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, preexec_fn=_limit, start_new_session=True)


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int | None, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        return None, out.decode(errors="replace"), err.decode(errors="replace")
    return proc.returncode, out.decode(errors="replace"), err.decode(errors="replace")


def run(argv: list[str], cwd: str, timeout: float = RUN_TIMEOUT) -> tuple[int | None, str, str]:
    return finish(start(argv, cwd), timeout)


def lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.strip()]


def tree(folder: str) -> dict[str, tuple]:
    """Every file below ``folder`` (links as links): relpath -> (key, bytes)."""
    out = {}
    for base, dirs, names in os.walk(folder):
        for name in names + [d for d in dirs if os.path.islink(os.path.join(base, d))]:
            path = os.path.join(base, name)
            rel = os.path.relpath(path, folder)
            if os.path.islink(path):
                out[rel] = ("link", os.readlink(path))
                continue
            with open(path, "rb") as fh:
                out[rel] = (file_key(path), fh.read())
    return out


# --------------------------------------------------------------------------- commands
@dataclass
class Command:
    """One command of the hostile run.

    ``old`` and ``new`` are argv with ``{out}`` (the folder) and ``{inputs}``; ``targets``
    are (mode, relpath): the signal comes when that file is staged ("staged") or replaced
    ("changed"). ``progress`` names files that are kept progress (draws, flights), not the
    result set; ``group`` splits the set into sets committed on their own (duplex' points).
    """

    name: str
    old: list[str]
    new: list[str]
    targets: list[tuple[str, str]]
    progress: str = r"$^"
    unit: str | None = None  # "draw" / "flight": the line counts them
    points: bool = False
    link_folders: list[str] = field(default_factory=list)
    remove: list[str] = field(default_factory=list)  # from the earlier run, before the new

    def argv(self, which: str, out: str, inputs: str) -> list[str]:
        return [a.format(out=out, inputs=inputs) for a in getattr(self, which)]

    def is_progress(self, rel: str) -> bool:
        return re.search(self.progress, rel) is not None

    def group(self, rel: str) -> str:
        return os.path.dirname(rel) if self.points else "set"

    def kept(self, folder: str) -> int:
        """Draws or flights on disk."""
        n = 0
        for base, _, names in os.walk(folder):
            n += sum(1 for x in names if x.endswith(".json") and not x.endswith(".failed.json")
                     and self.is_progress(os.path.relpath(os.path.join(base, x), folder)))
        return n


N3 = ["--N", "3", "--no-progress"]
COMMANDS = [
    Command("solve", ["solve", "--method", "benchmark1", "--plot", "--out", "{out}/b1.json"] + N3,
            ["solve", "--method", "benchmark1", "--plot", "--seed", "1", "--out",
             "{out}/b1.json"] + N3,
            [("staged", "b1.json"), ("changed", "b1.json"), ("changed", "b1_trajectory.pdf")]),
    Command("compare", ["compare", "--methods", "joint,benchmark1", "--out", "{out}"] + N3,
            ["compare", "--methods", "benchmark1,benchmark2", "--seed", "1", "--out",
             "{out}"] + N3,
            [("staged", "comparison.csv"), ("changed", "comparison.csv"),
             ("changed", "solutions/benchmark2.json"), ("changed", "energy_breakdown.pdf")],
            link_folders=["solutions"]),
    Command("sweep", ["sweep", "--t-values", "0.8,1.6", "--methods", "benchmark1,benchmark2",
                      "--out", "{out}"] + N3,
            ["sweep", "--t-values", "0.8,1.2,1.6", "--methods", "benchmark1,benchmark2",
             "--out", "{out}"] + N3,
            [("staged", "sweep.csv"), ("changed", "sweep.csv"), ("changed", "sweep.json"),
             ("changed", "fig2_energy_vs_t.pdf")]),
    Command("figures", ["figures", "--results", "{inputs}/cmp0", "--out", "{out}"],
            ["figures", "--results", "{inputs}/cmp1", "--out", "{out}"],
            [("staged", "fig1_trajectories.png"), ("changed", "fig1_trajectories.png"),
             ("changed", "energy_breakdown.png"), ("changed", "slots_benchmark1.pdf")]),
    Command("montecarlo", ["montecarlo", "--methods", "benchmark1", "--n-seeds", "2", "--serial",
                           "--out", "{out}"] + N3,
            ["montecarlo", "--methods", "benchmark1", "--n-seeds", "4", "--serial",
             "--out", "{out}"] + N3,
            [("changed", "draw_000002.json"), ("changed", "draw_000003.json"),
             ("staged", "summary.csv"), ("changed", "summary.csv"),
             ("changed", "summary.json")],
            progress=r"draw_\d+\.json$", unit="draw"),
    Command("duplex", ["duplex", "--harvesters", "linear", "--kappas", "0.005", "--betas",
                       "0.001,0.1", "--n-seeds", "1", "--serial", "--out", "{out}"] + N3,
            ["duplex", "--harvesters", "linear", "--kappas", "0.005", "--betas", "0.001,0.1",
             "--n-seeds", "2", "--serial", "--out", "{out}"] + N3,
            [("changed", "linear_kappa0.005_joint-hd/draw_000001.json"),
             ("changed", "linear_kappa0.005_beta0.1_joint/draw_000001.json"),
             ("changed", "linear_kappa0.005_beta0.1_joint/summary.csv"),
             ("staged", "duplex.json"), ("changed", "duplex.json"),
             ("changed", "duplex_ratio.pdf")],
            progress=r"draw_\d+\.json$", unit="draw", points=True,
            link_folders=["linear_kappa0.005_beta0.1_joint"]),
    Command("fly", ["fly", "--policy", "hedged", "--plot", "--out", "{out}"] + N3,
            ["fly", "--policy", "hedged", "--plot", "--seed", "1", "--out", "{out}"] + N3,
            [("staged", "flight.json"), ("changed", "flight.json"),
             ("changed", "flight_slots.pdf")]),
    Command("fly-study", ["fly-study", "--quick", "--policies", "oracle,hedged", "--serial",
                          "--no-progress", "--out", "{out}"],
            # the same study (a folder of another configuration is refused, exit 2), two
            # of its flights deleted: they are flown again and the set is written again
            ["fly-study", "--quick", "--policies", "oracle,hedged", "--serial",
             "--no-progress", "--out", "{out}"],
            [("changed", "flights/hedged/s000000_r0000.json"),
             ("changed", "flights/hedged/s000001_r0000.json"), ("staged", "flights.csv"),
             ("changed", "flights.csv"), ("changed", "summary.json"),
             ("changed", "flight_slots.pdf")],
            progress=r"^flights/.*\.json$", unit="flight",
            link_folders=["flights", "flights/hedged"],
            remove=["flights/hedged/s000000_r0000.json", "flights/hedged/s000001_r0000.json"]),
]


# --------------------------------------------------------------------------- the report
class Report:
    def __init__(self) -> None:
        self.rows: list[dict] = []

    def add(self, command: str, kind: str, detail: str, expected: str, observed: str,
            held: bool | None) -> None:
        """``held`` None: not applicable here (counted apart, with its reason)."""
        row = {"command": command, "kind": kind, "detail": detail, "expected": expected,
               "observed": observed[:600], "held": held}
        self.rows.append(row)
        mark = {True: "held", False: "FAILED", None: "n/a"}[held]
        print(f"[{mark:6}] {command:10} {kind:9} {detail}: {observed[:240]}", flush=True)

    def summary(self) -> dict:
        kinds: dict[str, dict] = {}
        for r in self.rows:
            k = kinds.setdefault(r["kind"], {"cases": 0, "held": 0, "failed": 0, "n/a": 0})
            k["cases"] += 1
            k[{True: "held", False: "failed", None: "n/a"}[r["held"]]] += 1
        return kinds


# --------------------------------------------------------------------------- judging a folder
def judge_set(cmd: Command, before: dict, after: dict, ref_names: set[str]) -> tuple[str, str]:
    """("old" | "new" | "mixed", detail) of the result set(s) in ``after`` (a tree of the
    folder) against ``before`` (the earlier run, as copied) and the reference run's names."""
    groups: dict[str, dict[str, str]] = {}
    for rel in sorted(set(before) | ref_names):
        if cmd.is_progress(rel) or os.path.basename(rel) == "study.json":
            continue
        in_old, in_new, now = rel in before, rel in ref_names, after.get(rel)
        if in_old:
            if now == before[rel]:
                state = "old"  # the same inode, mtime and bytes as the copy
            elif now is None:
                state = "new" if not in_new else "removed"  # superseded, or lost
            else:
                state = "new"
        else:
            state = "new" if now is not None else "old"
        groups.setdefault(cmd.group(rel), {})[rel] = state
    verdicts, details = set(), []
    for name, files in groups.items():
        states = set(files.values())
        if states == {"old"} or states == {"new"}:
            verdicts.add(states.pop())
        else:
            verdicts.add("mixed")
            details.append(f"{name or '.'}: " + ", ".join(f"{f}={s}" for f, s in files.items()))
    if "mixed" in verdicts:
        return "mixed", "; ".join(details)
    if cmd.points:  # each point's set and the study's tables: whole, one by one
        top = {s for g, f in groups.items() if g == "" for s in f.values()}
        if top == {"new"} and "old" in verdicts:
            return "mixed", "the study's tables are new, a point's tables old"
        return ("new" if top == {"new"} else "old"), ""
    return verdicts.pop() if verdicts else "old", ""


def judge_line(cmd: Command, line: str, state: str, folder: str, nothing_changed: bool
               ) -> str | None:
    """Why the line is false for the folder, or None."""
    if NOTHING in line:
        return None if nothing_changed else "says nothing changed, but files changed"
    m = re.search(r"(\d+) finished (draw|flight)\(s\) kept in", line)
    if m:
        if int(m.group(1)) != cmd.kept(folder):
            return f"counts {m.group(1)}, {cmd.kept(folder)} on disk"
        return None if state == "old" else "says the study resumes, but its new set is there"
    m = re.search(r"the study was complete first: (\d+) finished", line)
    if m:
        if int(m.group(1)) != cmd.kept(folder):
            return f"counts {m.group(1)}, {cmd.kept(folder)} on disk"
        return None if state == "new" else "says complete, but the set is the earlier one"
    if "completed first" in line:
        return None if state == "new" else "says the set was completed, but it is the old one"
    if "nothing of this result set was written" in line or "are as before" in line:
        return None if state == "old" else "says nothing of the set, but the set is new"
    return "an unknown line"


# --------------------------------------------------------------------------- (a) signals
def watch(proc: subprocess.Popen, predicate, sig: int, timeout: float) -> int | None:
    """Send ``sig`` when ``predicate()`` becomes true; the time it was sent (ns, the clock
    of file times), None if the process ended first."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if proc.poll() is not None or time.monotonic() > deadline:
            return None
        time.sleep(POLL)
    sent = time.time_ns()
    proc.send_signal(sig)
    return sent


def last_commit(folder: str) -> int:
    """When the last file below ``folder`` was renamed into place (its ctime, ns)."""
    return max((os.lstat(os.path.join(b, n)).st_ctime_ns for b, _, ns in os.walk(folder)
                for n in ns), default=0)


def fresh(template: str, base: str, remove: list[str] = ()) -> tuple[str, str]:
    """A sandbox holding a copy of ``template`` (less ``remove``) as its ``out`` and an
    ``outside`` folder."""
    sandbox = tempfile.mkdtemp(dir=base)
    out = os.path.join(sandbox, "out")
    shutil.copytree(template, out, symlinks=True)
    for rel in remove:
        os.unlink(os.path.join(out, rel))
    os.mkdir(os.path.join(sandbox, "outside"))
    return sandbox, out


def outside_changes(sandbox: str) -> list[str]:
    return sorted(os.path.join(b, n) for b, _, ns in os.walk(sandbox)
                  if not os.path.relpath(b, sandbox).split(os.sep)[0] == "out" for n in ns)


def signal_cases(cmd: Command, report: Report, templates: dict, inputs: str, base: str,
                 quick: bool) -> None:
    old, ref_names = templates[cmd.name]
    sigs = list(SIGNALS)
    for i, (mode, rel) in enumerate(cmd.targets):
        for sig in ([sigs[i % 3]] if quick else sigs):
            word, status = SIGNALS[sig]
            detail = f"{signal.Signals(sig).name} when {rel} is {mode}"
            sandbox, out = fresh(old, base, cmd.remove)
            before = tree(out)
            path = os.path.join(out, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            predicate = (staged(os.path.dirname(path), os.path.basename(path)) if mode == "staged"
                         else changed(path))
            proc = start(cmd.argv("new", out, inputs), sandbox)
            fired = watch(proc, predicate, sig, RUN_TIMEOUT)
            code, _, err = finish(proc, EXIT_TIMEOUT)
            if fired is None:
                report.add(cmd.name, "signal", detail, "the watched change comes",
                           f"exit {code} before it: {err[-200:]}", None)
                shutil.rmtree(sandbox)
                continue
            after = tree(out)
            state, why = judge_set(cmd, before, after, ref_names)
            errs = lines(err)
            problems = []
            late = code == 0 and state == "new" and not errs and fired > last_commit(out)
            if code != status and not late:
                problems.append(f"exit {code}, not {status}")
            if state == "mixed":
                problems.append(f"mixed set ({why})")
            if late:
                pass  # after its last commit the command has ended: the signal is ignored
            elif len(errs) != 1 or "Traceback" in err:
                problems.append(f"{len(errs)} lines")
            elif not errs[0].startswith(word + ": "):
                problems.append(f"line does not start with {word!r}")
            else:
                nothing = {k: v[1] for k, v in after.items()} == \
                    {k: v[1] for k, v in before.items()} and all(
                        after[k][0] == before[k][0] for k in after if after[k][0] != "link")
                false = judge_line(cmd, errs[0], state, out, nothing)
                if false:
                    problems.append(f"false line: {false}")
            if leftovers(out):
                problems.append(f"leftovers {leftovers(out)}")
            if outside_changes(sandbox):
                problems.append(f"written outside --out: {outside_changes(sandbox)}")
            observed = f"exit {code}, set {state}, line {errs[-1] if errs else ''!r}" + (
                " (the signal came after the set's last rename, as the command ended: "
                "ignored by design, casadi_uav/launch.py)" if late else "")
            report.add(cmd.name, "signal", detail,
                       f"exit {status}, the earlier set or the new one, a true line",
                       observed + ("; " + "; ".join(problems) if problems else ""),
                       not problems)
            shutil.rmtree(sandbox)


def complete_case(cmd: Command, report: Report, templates: dict, inputs: str, base: str
                  ) -> None:
    """The new command to completion over the earlier set: the reference run's names."""
    old, ref_names = templates[cmd.name]
    sandbox, out = fresh(old, base, cmd.remove)
    code, _, err = run(cmd.argv("new", out, inputs), sandbox)
    names = {r for r in tree(out) if not cmd.is_progress(r)}
    want = {r for r in ref_names if not cmd.is_progress(r)}
    problems = []
    if code != 0:
        problems.append(f"exit {code}: {err[-300:]}")
    if names != want:
        problems.append(f"left {sorted(names - want)}, missing {sorted(want - names)}")
    report.add(cmd.name, "signal", "no signal: the new run over the earlier set",
               "exit 0, the reference run's files and no other",
               "; ".join(problems) or f"exit 0, {len(names)} files as the reference", not problems)
    shutil.rmtree(sandbox)


# --------------------------------------------------------------------------- (b) full disk
def mount_small(point: str, size: str) -> str | None:
    os.makedirs(point, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", point],
                          capture_output=True, text=True)
    return None if done.returncode == 0 else (done.stderr.strip() or f"exit {done.returncode}")


def full_disk_cases(cmd: Command, report: Report, templates: dict, inputs: str, base: str,
                    quick: bool) -> None:
    old, ref_names = templates[cmd.name]
    for leave in ([8 << 10] if quick else [0, 8 << 10, 48 << 10]):
        detail = f"{leave >> 10} KiB free"
        point = os.path.join(base, f"fs-{cmd.name}-{leave}")
        why = mount_small(point, "16m")
        if why:
            report.add(cmd.name, "full-disk", detail, "a small tmpfs",
                       f"skipped: cannot mount ({why})", None)
            return
        try:
            out = os.path.join(point, "out")
            shutil.copytree(old, out, symlinks=True)
            for rel in cmd.remove:
                os.unlink(os.path.join(out, rel))
            before = tree(out)
            filler = fill(point, leave)
            code, _, err = run(cmd.argv("new", out, inputs), point)
            os.unlink(filler)
            after = tree(out)
            state, why = judge_set(cmd, before, after, ref_names)
            errs = lines(err)
            problems = []
            if code == 0:
                problems = [] if state == "new" else [f"exit 0 with set {state}"]
                observed = f"exit 0: the new set fitted ({state})"
                report.add(cmd.name, "full-disk", detail, "exit 1 naming the file, the earlier set",
                           observed + ("; " + "; ".join(problems) if problems else ""),
                           None if not problems else False)
                continue
            if code != 1:
                problems.append(f"exit {code}, not 1")
            if state == "mixed":
                problems.append(f"mixed set ({why})")
            if len(errs) != 1 or "Traceback" in err:
                problems.append(f"{len(errs)} lines: {err[-300:]}")
            elif not ("No space left on device" in errs[0] and
                      re.search(r"could not write '" + re.escape(out), errs[0])):
                problems.append("the line names no file or no cause")
            elif cmd.unit and f"finished {cmd.unit}(s) kept" in errs[0]:
                m = re.search(rf"(\d+) finished {cmd.unit}\(s\) kept", errs[0])
                if int(m.group(1)) != cmd.kept(out):
                    problems.append(f"counts {m.group(1)}, {cmd.kept(out)} on disk")
            if state != "old":
                problems.append(f"set {state} after a failed write")
            if leftovers(out):
                problems.append(f"leftovers {leftovers(out)}")
            report.add(cmd.name, "full-disk", detail, "exit 1, one line naming the file, the "
                       "earlier set", f"exit {code}, set {state}, line "
                       f"{errs[-1] if errs else ''!r}" +
                       ("; " + "; ".join(problems) if problems else ""), not problems)
        finally:
            subprocess.run(["umount", point], check=False)
            shutil.rmtree(point, ignore_errors=True)


# --------------------------------------------------------------------------- (c) forged
def load(path: str) -> dict:
    with open(path) as fh:
        return json.load(fh)


def dump(path: str, obj: dict) -> None:
    with open(path, "w") as fh:
        json.dump(obj, fh)


def forged_cases(report: Report, templates: dict, inputs: str, base: str) -> None:
    def sandbox_of(name: str) -> tuple[str, str]:
        return fresh(templates[name][0], base)

    # solution files, read by figures
    for what, edit in [
        ("benchmark1.json carries joint's decision (q, P, X, energies)",
         lambda b, j: b.update({k: j[k] for k in ("q", "P", "X", "energy", "propulsion_energy",
                                                  "wpt_energy", "bits")})),
        ("joint.json relabelled benchmark1 (and its file named so)",
         lambda b, j: b.update({**j, "method": "benchmark1"})),
        ("joint.json given a hybrid decision (fractions)",
         lambda b, j: j.update({"fractions": [[0.0, 1.0, 0.0]] * len(j["q"])})),
    ]:
        sandbox, out = fresh(os.path.join(inputs, "cmp0"), base)
        b_path, j_path = (os.path.join(out, "solutions", f"{m}.json") for m in
                          ("benchmark1", "joint"))
        b, j = load(b_path), load(j_path)
        edit(b, j)
        dump(b_path, b)
        dump(j_path, j)
        code, stdout, err = run(["figures", "--results", out, "--out",
                                 os.path.join(sandbox, "figs")], sandbox)
        figs = os.path.join(sandbox, "figs")
        ok = code == 2 and ".json" in err and (not os.path.isdir(figs) or not os.listdir(figs))
        report.add("figures", "forged", what, "exit 2 naming the file",
                   f"exit {code}: {lines(err)[-1] if lines(err) else ''}", ok)
        shutil.rmtree(sandbox)

    # a forged certified verdict / diagnosis on a feasible solution
    sandbox, out = fresh(os.path.join(inputs, "cmp0"), base)
    b_path = os.path.join(out, "solutions", "benchmark1.json")
    b = load(b_path)
    b["info"] = {**b.get("info", {}), "infeasibility_certified": True,
                 "diagnosis": {"certified": True, "message": "FORGED: buy a bigger UAV",
                               "min_p_max": 1e-9}}
    b["status"], b["feasible"] = "infeasible", False
    dump(b_path, b)
    code, stdout, err = run(["figures", "--results", out, "--out",
                             os.path.join(sandbox, "figs")], sandbox)
    shown = "FORGED" in stdout + err
    report.add("figures", "forged", "a feasible benchmark1.json claims a certified "
               "infeasibility and a diagnosis", "the verdict recomputed (feasible), the "
               "diagnosis never shown", f"exit {code}, forged text shown: {shown}; "
               f"{(lines(err) or [''])[-1]}", code in (0, 2) and not shown)
    shutil.rmtree(sandbox)

    # a draw file: benchmark1's record carries the joint decision; a forged timing
    mc = ["montecarlo", "--methods", "joint,benchmark1", "--n-seeds", "1", "--serial",
          "--N", "3", "--no-progress", "--out"]
    for what in ("benchmark1's record carries joint's decision", "a solve_time of 1e-9 s"):
        sandbox = tempfile.mkdtemp(dir=base)
        out = os.path.join(sandbox, "mc")
        run(mc + [out], sandbox)
        true = {r["method"]: r for r in load(os.path.join(out, "summary.json"))["summary"]}
        draw_path = os.path.join(out, "draw_000000.json")
        draw = load(draw_path)
        joint, bench = draw["records"]["joint"], draw["records"]["benchmark1"]
        if "decision" in what:
            for key in ("q", "P", "X"):
                bench["solution"][key] = joint["solution"][key]
            for key in ("energy", "propulsion_energy", "wpt_energy", "status", "feasible"):
                bench[key] = bench["solution"][key] = joint[key]
        else:
            bench["solve_time"] = bench["solution"]["solve_time"] = 1e-9
        dump(draw_path, draw)
        code, stdout, err = run(mc + [out], sandbox)
        rows = {r["method"]: r for r in load(os.path.join(out, "summary.json"))["summary"]}
        if "decision" in what:
            ok = code == 0 and rows["benchmark1"]["mean"] == true["benchmark1"]["mean"]
            observed = (f"exit {code}, benchmark1 mean {rows['benchmark1']['mean']:.6g} "
                        f"(true {true['benchmark1']['mean']:.6g}, joint "
                        f"{true['joint']['mean']:.6g}); {stdout.strip().splitlines()[-1:]}")
        else:
            t = rows["benchmark1"]["mean_solve_time"]
            summary = load(os.path.join(out, "summary.json"))
            marked = any("read" in key for key in summary) or any(
                "read" in key for row in summary["summary"] for key in row)
            ok = code == 0 and (t != 1e-9 or marked)
            observed = (f"exit {code}, summary.json mean_solve_time {t:.3g} s, the draw "
                        f"marked there as read back: {marked} (stdout: "
                        f"{stdout.strip().splitlines()[0] if stdout.strip() else ''})")
        report.add("montecarlo", "forged", f"draw file: {what}",
                   "solved again, or its timing not reported as measured", observed, ok)
        shutil.rmtree(sandbox)

    # flight files of a flight study
    fs = templates["fly-study"][0]
    oracle0 = load(os.path.join(fs, "flights", "oracle", "s000000_r0000.json"))
    true_rows = _flight_rows(fs)
    for what, edit in [
        ("hedged claims the oracle's decisions and energy",
         lambda f: f.update({k: oracle0[k] for k in ("q", "P", "X", "energy",
                                                     "propulsion_energy", "wpt_energy",
                                                     "bits", "delivered", "shortfall")})),
        ("hedged claims replan times of 1e-6 s",
         lambda f: f.update({"replan_times": [1e-6] * len(f["replan_times"]),
                             "replan_cpu_times": [1e-6] * len(f["replan_cpu_times"])})),
        ("hedged claims 50 fallbacks",
         lambda f: [s.update({"fallback": True, "fallbacks": 50}) for s in f["slots"]]),
    ]:
        sandbox, out = fresh(fs, base)
        path = os.path.join(out, "flights", "hedged", "s000000_r0000.json")
        flight = load(path)
        edit(flight)
        dump(path, flight)
        code, stdout, err = run(["fly-study", "--quick", "--policies", "oracle,hedged",
                                 "--serial", "--no-progress", "--out", out], sandbox)
        rows = _flight_rows(out)
        mine, true = rows.get(("hedged", "0")), true_rows[("hedged", "0")]
        if code == 2:
            ok, observed = ".json" in err, f"exit 2: {lines(err)[-1]}"
        elif code != 0 or mine is None:
            ok, observed = False, f"exit {code}: {err[-300:]}"
        else:
            energy_ok = abs(float(mine["energy"]) - float(true["energy"])) <= \
                1e-6 * abs(float(true["energy"]))
            replan_ok = mine["replan_median"] not in ("1e-06",) and \
                float(mine["replan_median"] or 0) > 1e-5
            fallback_ok = mine["fallbacks"] == true["fallbacks"]
            ok = energy_ok and replan_ok and fallback_ok
            observed = (f"exit 0, energy {float(mine['energy']):.6g} (true "
                        f"{float(true['energy']):.6g}), replan median {mine['replan_median']}, "
                        f"fallbacks {mine['fallbacks']} (true {true['fallbacks']})")
        report.add("fly-study", "forged", f"flight file: {what}",
                   "flown again (the true numbers) or refused naming the file", observed, ok)
        shutil.rmtree(sandbox)

    # sweep rows, read by figures
    for what, edit in [
        ("benchmark2's energy halved", lambda r: r.update({"energy": r["energy"] / 2})),
        ("benchmark2's row relabelled joint", lambda r: r.update({"method": "joint"})),
        ("an energy of 1e308", lambda r: r.update({"energy": 1e308})),
        ("a propulsion energy that does not add up",
         lambda r: r.update({"propulsion_energy": r["propulsion_energy"] + 1.0})),
        ("energy and WPT energy lowered together (self-consistent)",
         lambda r: r.update({"energy": r["energy"] - r["wpt_energy"] / 2,
                             "wpt_energy": r["wpt_energy"] / 2})),
    ]:
        sandbox, out = fresh(templates["sweep"][0], base)
        obj = load(os.path.join(out, "sweep.json"))
        row = [r for r in obj["rows"] if r["method"] == "benchmark2"][-1]
        edit(row)
        dump(os.path.join(out, "sweep.json"), obj)
        code, stdout, err = run(["figures", "--results", out, "--out",
                                 os.path.join(sandbox, "figs")], sandbox)
        ok = code == 2 and "sweep.json" in err
        report.add("figures", "forged", f"sweep row: {what}",
                   "refused naming the row (the energies are checked against the scenario)",
                   f"exit {code}: {(lines(err) or [''])[-1]}", ok)
        shutil.rmtree(sandbox)


def _flight_rows(folder: str) -> dict:
    import csv

    with open(os.path.join(folder, "flights.csv")) as fh:
        return {(r["policy"], r["seed"]): r for r in csv.DictReader(fh)}


# --------------------------------------------------------------------------- (d) links
def link_cases(cmd: Command, report: Report, templates: dict, inputs: str, base: str) -> None:
    old, ref_names = templates[cmd.name]
    cases = [("folder", f) for f in cmd.link_folders]
    files = sorted(r for r in ref_names if not cmd.is_progress(r) and "/" not in r)
    cases += [("file", files[0])]
    if cmd.unit:
        cases += [("file", sorted(r for r in ref_names if cmd.is_progress(r))[-1])]
    for kind, rel in cases:
        sandbox, out = fresh(old, base, cmd.remove)
        outside = os.path.join(sandbox, "outside")
        path = os.path.join(out, rel)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)
        elif os.path.lexists(path):
            os.unlink(path)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        os.symlink(outside if kind == "folder" else os.path.join(outside, "victim"), path)
        code, _, err = run(cmd.argv("new", out, inputs), sandbox)
        written = sorted(os.listdir(outside))
        problems = []
        if written:
            problems.append(f"written outside: {written}")
        if kind == "folder" and code != 2:
            problems.append(f"exit {code}, not 2")
        if kind == "folder" and code == 2 and "symbolic link" not in err:
            problems.append("the line does not say symbolic link")
        if kind == "file" and code not in (0, 2):
            problems.append(f"exit {code}")
        if kind == "file" and code == 0 and os.path.islink(path):
            problems.append("the link is still there after a complete run")
        report.add(cmd.name, "links", f"{rel} -> a folder outside --out ({kind})",
                   "exit 2, nothing outside" if kind == "folder" else
                   "replaced (exit 0) or refused (exit 2), nothing written through it",
                   f"exit {code}: {(lines(err) or [''])[-1][:200]}" +
                   ("; " + "; ".join(problems) if problems else ""), not problems)
        shutil.rmtree(sandbox)


# --------------------------------------------------------------------------- (e) bounds
def count_options() -> dict[str, list[str]]:
    """Every command's bounded count options, from the parser."""
    found: dict[str, list[str]] = {}
    for name, sub in build_parser()._subparsers._group_actions[0].choices.items():
        for action in sub._actions:
            tname = getattr(action.type, "__name__", "")
            if tname.startswith("bounded_int("):
                found.setdefault(name, []).append(action.option_strings[0])
    return found


REQUIRED = {"solve": ["--method", "joint"], "fly": ["--policy", "hedged"],
            "figures": ["--results", "{inputs}/cmp0"]}
LISTS = {"sweep": ["--t-values"], "duplex": ["--betas", "--kappas"]}


def bounds_cases(report: Report, inputs: str, base: str) -> None:
    for command, options in count_options().items():
        cases = []
        for option in options:
            bound = OPTION_BOUNDS[option]
            if bound.high < 10**9:
                cases.append((option, [option, str(10**9)], str(bound.high)))
            cases.append((option, [option, str(bound.high + 1)], str(bound.high)))
        for option in LISTS.get(command, []):
            n = OPTION_BOUNDS["values"].high + 1
            cases.append((option, [option, ",".join(f"{1 + i * 1e-4:.4f}" for i in range(n))],
                          str(OPTION_BOUNDS["values"].high)))
        if command == "fly-study":
            cases.append(("policy 'hedged:", ["--policies", "oracle,hedged:1000000000"],
                          str(OPTION_BOUNDS["--samples"].high)))
        for option, argv, high in cases:
            sandbox = tempfile.mkdtemp(dir=base)
            out = os.path.join(sandbox, "out")
            full = [command] + [a.format(inputs=inputs) for a in REQUIRED.get(command, [])] + \
                argv + ["--out", out]
            t0 = time.monotonic()
            proc = start(full, sandbox)
            code, usage = None, None
            while time.monotonic() - t0 < 30 * BOUND_SECONDS:
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
                if pid:
                    code = os.waitstatus_to_exitcode(status)
                    break
                time.sleep(0.01)
            else:
                os.killpg(proc.pid, signal.SIGKILL)
                _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = code
            err = proc.stderr.read().decode(errors="replace")
            seconds = time.monotonic() - t0
            rss = usage.ru_maxrss * 1024
            errs = lines(err)
            line = errs[-1] if errs else ""
            problems = []
            if code != 2:
                problems.append(f"exit {code}")
            if seconds > BOUND_SECONDS:
                problems.append(f"{seconds:.1f} s")
            if rss > BOUND_RSS:
                problems.append(f"{rss / 2**20:.0f} MiB")
            if option not in line:
                problems.append("the line does not name the option")
            if high not in line.replace(",", "").replace("_", ""):
                problems.append("the line does not name the bound")
            if os.path.exists(out):
                problems.append("wrote --out")
            shown = " ".join(a if len(a) < 30 else a[:12] + "..." for a in argv)
            report.add(command, "bounds", shown, f"exit 2 within {BOUND_SECONDS:.0f} s naming "
                       f"{option} and {high}", f"exit {code}, {seconds:.2f} s, "
                       f"{rss / 2**20:.0f} MiB: {line[:200]}" +
                       ("; " + "; ".join(problems) if problems else ""), not problems)
            shutil.rmtree(sandbox)


# --------------------------------------------------------------------------- main
def prepare(base: str, inputs: str) -> dict:
    """The earlier run and the reference new run of every command (templates)."""
    for name, seed, methods in (("cmp0", "0", "joint,benchmark1"),
                                ("cmp1", "1", "benchmark1,benchmark2")):
        code, _, err = run(["compare", "--methods", methods, "--seed", seed, "--N", "3",
                            "--no-progress", "--out", os.path.join(inputs, name)], inputs)
        if code != 0:
            raise SystemExit(f"compare for figures' inputs failed: {err[-800:]}")
    templates = {}
    for cmd in COMMANDS:
        old = os.path.join(base, "templates", cmd.name, "old")
        ref = os.path.join(base, "templates", cmd.name, "new")
        for which, folder in (("old", old), ("new", ref)):
            os.makedirs(folder)
            code, _, err = run(cmd.argv(which, folder, inputs), os.path.dirname(folder))
            if code != 0:
                raise SystemExit(f"{cmd.name} ({which}) failed: {err[-800:]}")
        templates[cmd.name] = (old, set(tree(ref)))
        print(f"prepared {cmd.name}: {len(tree(old))} files before, {len(tree(ref))} in the "
              "reference", flush=True)
    return templates


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one signal per target")
    parser.add_argument("--out", default=None, help="folder of hostile.json")
    parser.add_argument("--commands", default=None, help="comma-separated subset")
    parser.add_argument("--kinds", default="signal,full-disk,forged,links,bounds")
    args = parser.parse_args(argv)
    kinds = set(args.kinds.split(","))
    chosen = [c for c in COMMANDS if not args.commands or c.name in args.commands.split(",")]
    t0 = time.monotonic()
    report = Report()
    with tempfile.TemporaryDirectory(prefix="hostile-") as base:
        inputs = os.path.join(base, "inputs")
        os.makedirs(inputs)
        templates = prepare(base, inputs)
        for cmd in chosen:
            if "signal" in kinds:
                complete_case(cmd, report, templates, inputs, base)
                signal_cases(cmd, report, templates, inputs, base, args.quick)
            if "full-disk" in kinds:
                full_disk_cases(cmd, report, templates, inputs, base, args.quick)
            if "links" in kinds:
                link_cases(cmd, report, templates, inputs, base)
        if "forged" in kinds:
            forged_cases(report, templates, inputs, base)
        if "bounds" in kinds:
            bounds_cases(report, inputs, base)
    summary = report.summary()
    seconds = time.monotonic() - t0
    print(f"\n{'kind':10} {'cases':>6} {'held':>6} {'failed':>7} {'n/a':>5}")
    for kind, k in summary.items():
        print(f"{kind:10} {k['cases']:6d} {k['held']:6d} {k['failed']:7d} {k['n/a']:5d}")
    total = {key: sum(k[key] for k in summary.values()) for key in ("cases", "held", "failed",
                                                                    "n/a")}
    print(f"{'all':10} {total['cases']:6d} {total['held']:6d} {total['failed']:7d} "
          f"{total['n/a']:5d}   ({seconds / 60:.1f} min)")
    for r in report.rows:
        if r["held"] is False:
            print(f"FAILED {r['command']} {r['kind']} {r['detail']}: {r['observed']}")
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        import casadi

        with open(os.path.join(args.out, "hostile.json"), "w") as fh:
            json.dump({"machine": {**machine_info(), "casadi": casadi.__version__},
                       "quick": args.quick, "seconds": seconds, "summary": summary,
                       "total": total, "rows": report.rows}, fh, indent=1)
    return 1 if total["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
