"""Check that the energies of the methods have not changed since a recorded reference.

The committed reference (``benchmarks/reference_energies.json``) holds the energies of the
methods on ``Scenario.generate(seed, t_move=1.0)`` for seeds 0-9: ``energies`` with the paper's
linear harvester (each method as first recorded), ``logistic`` with Boshkovska's logistic
harvester, ``rotary-wing`` with the rotary-wing UAV of Zeng et al. (linear harvester), and
``flights``: the energy of every flight policy (``casadi_uav.flight``) on the paper scenario of
seeds 0-2 (sample seed 0). A refactor must reproduce each to :data:`REL_TOL` relative.

The SCA's energies depend on where its stopping rule (relative change below 1e-4) stops, and
round-off moves that point between machines (measured up to 1.1e-4 between the Intel Xeon
machine of the record and an AMD EPYC machine), so against a record of ANOTHER machine the SCA
methods are compared at :data:`REL_TOL_SCA_OTHER_MACHINE`. For a refactor, record this machine
first (``--record``) and compare against that record (``--against``): then every method,
the SCA included, must agree to :data:`REL_TOL`.

Usage::

    python benchmarks/reference_energies.py                       # vs the committed record
    python benchmarks/reference_energies.py --record before.json  # this machine's energies
    python benchmarks/reference_energies.py --against before.json # vs a record of this machine
    python benchmarks/reference_energies.py --quick               # IPOPT methods, seeds 0-1

Exit status 0 when every energy agrees, 1 otherwise (the table says which).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from processes import machine_info

from casadi_uav import METHODS, Scenario
from casadi_uav.io import write_json
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC, ZENG_ROTARY_WING

#: Largest relative difference allowed against a record (a refactor: "equal to 1e-9").
REL_TOL = 1e-9
#: SCA methods against a record made on another machine (module docstring).
REL_TOL_SCA_OTHER_MACHINE = 1e-3
REFERENCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "reference_energies.json")
#: The cases of the record: key of the record -> Scenario.generate overrides.
HARVESTERS = {"energies": {}, "logistic": {"harvester": dict(BOSHKOVSKA_LOGISTIC)},
              "rotary-wing": {"propulsion": dict(ZENG_ROTARY_WING)}}
#: Key of the flight energies in a record (policy -> seed -> J).
FLIGHTS = "flights"
SEEDS = range(10)
FLIGHT_SEEDS = range(3)


def load_reference(path: str = REFERENCE) -> dict:
    """A record as a dict (``record[harvester_key][method][seed]``, J)."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _scenario(seed: int, key: str, t_move: float) -> Scenario:
    return Scenario.generate(seed, t_move=t_move, **HARVESTERS[key])


def _supports(method: str, key: str) -> bool:
    """Whether a method can take the scenarios of case ``key``."""
    try:
        METHODS[method].check_scenario(_scenario(0, key, 1.0))
    except ValueError:
        return False
    return True


def fly_all(policies: list[str], seeds, t_move: float = 1.0) -> dict:
    """Energies (J) of every flight policy on the paper scenario of each seed."""
    from casadi_uav.flight import fly, make_policy

    out: dict = {name: {} for name in policies}
    for seed in seeds:
        scenario = Scenario.generate(seed, t_move=t_move)
        for name in policies:
            out[name][str(seed)] = fly(make_policy(name), scenario, sample_seed=0).energy
    return out


def solve_all(methods: dict[str, list[str]], seeds, t_move: float = 1.0,
              policies: list[str] | None = None, flight_seeds=FLIGHT_SEEDS) -> dict:
    """Energies (J) of ``methods[harvester_key]`` on every seed, and of ``policies``'
    flights, as a record."""
    record: dict = {"t_move": t_move, "machine": machine_info()}
    if policies:
        record[FLIGHTS] = fly_all(policies, flight_seeds, t_move)
    for key, names in methods.items():
        record[key] = {name: {} for name in names}
        for seed in seeds:
            scenario = _scenario(seed, key, t_move)
            for name in names:
                record[key][name][str(seed)] = METHODS[name].run(scenario).energy
    return record


def compare(record: dict, reference: dict, same_machine: bool) -> list[dict]:
    """One row per (harvester, method, seed) present in both."""
    rows = []
    for key in (*HARVESTERS, FLIGHTS):
        for name, values in record.get(key, {}).items():
            for seed, energy in values.items():
                ref = reference.get(key, {}).get(name, {}).get(seed)
                if ref is None:
                    continue
                tol = REL_TOL if same_machine or not name.startswith("sca") \
                    else REL_TOL_SCA_OTHER_MACHINE
                rel = abs(energy - ref) / abs(ref)
                rows.append({"harvester": "linear" if key == "energies" else key,
                             "method": name, "seed": int(seed), "energy": energy,
                             "reference": ref, "relative_difference": rel, "tolerance": tol,
                             "agrees": rel <= tol})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="IPOPT-based methods on seeds 0-1 only")
    parser.add_argument("--record", metavar="JSON", help="write this machine's energies")
    parser.add_argument("--against", metavar="JSON",
                        help="compare with a record made on this machine (all at 1e-9)")
    args = parser.parse_args(argv)
    reference = load_reference(args.against or REFERENCE)
    seeds = range(2) if args.quick else SEEDS
    methods = {key: [m for m in METHODS if _supports(m, key)
                     and not (args.quick and m.startswith("sca"))]
               for key in HARVESTERS}
    from casadi_uav.flight import policy_names

    policies = [] if args.quick else list(policy_names())
    if not args.record:  # only what the reference has
        methods = {key: [m for m in names if m in reference.get(key, {})]
                   for key, names in methods.items()}
        policies = [p for p in policies if p in reference.get(FLIGHTS, {})]
    record = solve_all(methods, seeds, reference.get("t_move", 1.0), policies)
    if args.record:
        write_json(args.record, record)
        print(f"wrote {args.record}")
        return 0
    rows = compare(record, reference, same_machine=bool(args.against))
    print(f"{'harvester':>9s} {'method':>17s} {'seed':>4s} {'energy / J':>20s} "
          f"{'reference / J':>20s} {'rel. diff':>9s}")
    for r in rows:
        print(f"{r['harvester']:>9s} {r['method']:>17s} {r['seed']:4d} {r['energy']:20.15g} "
              f"{r['reference']:20.15g} {r['relative_difference']:9.1e}"
              f"{'' if r['agrees'] else '  DIFFERS'}")
    bad = [r for r in rows if not r["agrees"]]
    print(f"{len(rows) - len(bad)}/{len(rows)} agree (IPOPT methods to {REL_TOL:g}; SCA to "
          f"{REL_TOL if args.against else REL_TOL_SCA_OTHER_MACHINE:g})")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
