"""Argument types of the ``casadi-uav`` commands (argparse ``type=``) and the one table of
option bounds.

Each type turns a bad value into one line naming it (argparse then exits with status 2).
Every count option has an upper bound, :data:`OPTION_BOUNDS` (README, "Reliability"); a value
above it is refused before anything is allocated, and the memory a command will hold is
planned from its options (:func:`plan_memory`, against :data:`MEMORY_BUDGET`) before it
holds it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from .scenario import MAX_CHANNEL_ENTRIES, SIZE_LIMITS

__all__ = ["positive_int", "nonnegative_int", "nonnegative_float", "positive_float",
           "bounded_int", "Bound",
           "OPTION_BOUNDS", "MEMORY_BUDGET", "MemoryPlanError", "plan_memory",
           "bounds_table_markdown", "shown", "check_stacked_slots"]

#: Longest text of a bad value repeated in an error line (a 5000-digit number is cut).
SHOWN_CHARS = 40


def shown(text: str) -> str:
    """``text`` as an error line repeats it: at most :data:`SHOWN_CHARS` characters."""
    text = str(text)
    return text if len(text) <= SHOWN_CHARS else f"{text[:SHOWN_CHARS]}... ({len(text)} characters)"


@dataclass(frozen=True)
class Bound:
    """The accepted range of one count option.

    Attributes
    ----------
    low, high : int
        Both ends included.
    why : str
        Where the upper end comes from (the README's bounds table prints it).
    """

    low: int
    high: int
    why: str


#: Largest seed of a generated scenario or of sampled futures (2^63 - 1: every seed fits a
#: signed 64-bit integer in a CSV or JSON reader).
MAX_SEED = 2**63 - 1

#: The bound of every count option of every command, by flag. A value above it exits with
#: status 2 naming the flag and the bound, before anything is allocated.
OPTION_BOUNDS: dict[str, Bound] = {
    "--N": Bound(1, SIZE_LIMITS["N"], f"the scenario's range (M^2 N <= {MAX_CHANNEL_ENTRIES})"),
    "--K": Bound(1, SIZE_LIMITS["M"], "the scenario's range (K <= M)"),
    "--M": Bound(1, SIZE_LIMITS["M"], "the scenario's range"),
    "--seed": Bound(0, MAX_SEED, "a signed 64-bit integer"),
    "--sample-seed": Bound(0, MAX_SEED, "a signed 64-bit integer"),
    "--starts": Bound(1, 64, "starts run one after the other: 64 paper-size joint starts take "
                      "about a minute"),
    "--max-outer": Bound(1, 1000, "the SCA's outer loops (default 20)"),
    "--max-inner": Bound(1, 1000, "the SCA's inner iterations per loop (default 30)"),
    "--t-points": Bound(1, 1000, "moving times of a sweep, each a solve of every method"),
    "--n-seeds": Bound(1, 10_000, "draws of a study; each is a file and a record in memory "
                       "(planned, below)"),
    "--realizations": Bound(1, 1000, "true channel draws per seed of a flight study"),
    "--workers": Bound(1, 16, "worker processes; each holds NumPy, CasADi and a solver, "
                       "up to 256 MiB (planned, below)"),
    "--samples": Bound(1, 64, "sampled futures of a flight policy (the policies' own bound); "
                       "a plan stacks S copies of the horizon into one NLP, so also "
                       f"S N <= {SIZE_LIMITS['N']}, as for any scenario"),
    "values": Bound(1, 1000, "entries of a list option (--t-values, --betas, --kappas)"),
}

#: Memory a command may plan to hold for its records and worker processes, bytes (4 GiB;
#: the solvers' own working memory comes on top: the heavy methods check their size
#: separately, :data:`casadi_uav.records.SCA_MEMORY_LIMIT`).
MEMORY_BUDGET = 4 * 2**30
#: Memory of one stored Monte-Carlo record held by a study, bytes: measured 6.8 KiB per
#: (draw, method) with its share of the draw (tracemalloc, 20 draws of 2 methods at N = 8);
#: the solutions stay in the draw files.
RECORD_BYTES = 8 * 2**10
#: Memory of one worker process, bytes: measured 150-190 MiB resident once NumPy, CasADi and
#: the package are imported and a paper-size draw is solved.
WORKER_BYTES = 256 * 2**20


class MemoryPlanError(ValueError):
    """A command whose planned memory exceeds :data:`MEMORY_BUDGET` (names the options)."""


def plan_memory(parts: dict[str, float], options: str) -> float:
    """Check the memory a command plans to hold before it holds it.

    Parameters
    ----------
    parts : dict
        ``{what: bytes}``, e.g. ``{"72 points x 20 draws of records": 1.2e7}``.
    options : str
        The options that set the size (named in the error), e.g. ``"--n-seeds"``.

    Returns
    -------
    float
        The planned bytes.

    Raises
    ------
    MemoryPlanError
        The sum exceeds :data:`MEMORY_BUDGET`.
    """
    total = float(sum(parts.values()))
    if total > MEMORY_BUDGET:
        what = " + ".join(f"{name} ({value / 2**30:.3g} GiB)" for name, value in parts.items())
        raise MemoryPlanError(f"{options}: the command would hold about {total / 2**30:.3g} GiB "
                              f"({what}), above the planned limit of "
                              f"{MEMORY_BUDGET / 2**30:g} GiB (cli_types.MEMORY_BUDGET); "
                              "use smaller values")
    return total


def check_stacked_slots(samples: int | None, N: int) -> None:
    """A flight plan over ``samples`` sampled futures stacks S copies of the N-slot horizon
    into one NLP: S N must be within the slots of any scenario (``SIZE_LIMITS["N"]``).

    Raises
    ------
    ValueError
        Naming --samples, N and the bound.
    """
    if samples is not None and samples * N > SIZE_LIMITS["N"]:
        raise ValueError(f"--samples {samples} with N = {N}: a plan would stack "
                         f"{samples * N:,} slots into one NLP, above the {SIZE_LIMITS['N']:,} "
                         "slots of any scenario (S N <= SIZE_LIMITS['N'])")


def _integer(text: str) -> int:
    text = str(text).strip()
    digits = text.lstrip("+-")
    if len(digits) > 30 and digits.isdigit():  # no 5000-digit conversion
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is far above every bound")
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is not an integer") from None


def bounded_int(option: str):
    """The argparse type of the count option ``option``: an integer within
    :data:`OPTION_BOUNDS` [option]."""
    bound = OPTION_BOUNDS[option]

    def parse(text: str) -> int:
        value = _integer(text)
        if value < bound.low:
            raise argparse.ArgumentTypeError(f"'{shown(text)}' must be an integer >= "
                                             f"{bound.low}")
        if value > bound.high:
            raise argparse.ArgumentTypeError(
                f"{shown(text)} is above the bound {bound.high:,} of {option} ({bound.why}; "
                "cli_types.OPTION_BOUNDS)")
        return value

    parse.__name__ = f"bounded_int({option})"
    return parse


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"'{shown(text)}' must be an integer >= 1")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"'{shown(text)}' must be an integer >= 0")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"'{shown(text)}' must be a finite number > 0")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a number") from None
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"'{shown(text)}' must be a finite number >= 0")
    return value


def bounds_table_markdown() -> str:
    """The bounds table of the README ("Reliability"), from :data:`OPTION_BOUNDS`."""
    lines = ["| option | accepted | why |", "|---|---|---|"]
    for option, bound in OPTION_BOUNDS.items():
        name = "a list option's entries" if option == "values" else f"`{option}`"
        lines.append(f"| {name} | {bound.low:,} to {bound.high:,} | {bound.why} |")
    return "\n".join(lines)
