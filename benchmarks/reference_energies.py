"""Check that the energies of the methods have not changed since the recorded reference.

The reference (``benchmarks/reference_energies.json``) holds the energies of every method of
:data:`casadi_uav.METHODS` that existed before the architecture change of issue 11, on
``Scenario.generate(seed, t_move=1.0)`` for seeds 0-9, recorded on main (commit f3cbd50).
A refactor must reproduce each to REL_TOL relative.

Usage::

    python benchmarks/reference_energies.py            # all methods, seeds 0-9
    python benchmarks/reference_energies.py --quick    # joint and benchmarks, seeds 0-1

Exit status 0 when every energy agrees, 1 otherwise (the table says which).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from casadi_uav import METHODS, Scenario

#: Largest relative difference allowed against the reference (issue 11: "equal to 1e-9").
REL_TOL = 1e-9
REFERENCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "reference_energies.json")


def load_reference(path: str = REFERENCE) -> dict:
    """The reference file as a dict (``energies[method][seed]``, J)."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def compare(methods, seeds, reference: dict) -> list[dict]:
    """Solve each (method, seed) and compare with the reference; one row each."""
    rows = []
    t_move = reference["t_move"]
    for seed in seeds:
        scenario = Scenario.generate(seed, t_move=t_move)
        for name in methods:
            ref = reference["energies"][name][str(seed)]
            sol = METHODS[name].run(scenario)
            rel = abs(sol.energy - ref) / abs(ref)
            rows.append({"method": name, "seed": seed, "energy": sol.energy, "reference": ref,
                         "relative_difference": rel, "status": sol.status,
                         "agrees": rel <= REL_TOL})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="joint NLP and benchmarks on seeds 0-1 only")
    args = parser.parse_args(argv)
    reference = load_reference()
    methods = [m for m in reference["energies"] if m in METHODS]
    seeds = range(10)
    if args.quick:
        methods = [m for m in methods if not m.startswith("sca")]
        seeds = range(2)
    rows = compare(methods, seeds, reference)
    print(f"{'method':>17s} {'seed':>4s} {'energy / J':>20s} {'reference / J':>20s} "
          f"{'rel. diff':>9s}")
    for r in rows:
        print(f"{r['method']:>17s} {r['seed']:4d} {r['energy']:20.15g} {r['reference']:20.15g} "
              f"{r['relative_difference']:9.1e}{'' if r['agrees'] else '  DIFFERS'}")
    bad = [r for r in rows if not r["agrees"]]
    print(f"{len(rows) - len(bad)}/{len(rows)} agree to {REL_TOL:g} relative")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
