"""Run every benchmark once at its smallest size, so the benchmark suite cannot rot.

Timings are not asserted (quick mode: smallest sizes, 2 rounds; the JSON written is the one
``make_performance_doc.py`` reads). The doc generator, the quality study
(``benchmarks/quality.py --quick``), the factor study (``benchmarks/factors.py --quick``), the
scale study (``benchmarks/scale.py --quick``), the joint-vs-SCA study
(``benchmarks/joint_vs_sca.py --quick``), the small-noise study
(``benchmarks/small_noise.py --quick``) and the range corners (``benchmarks/ranges.py
--quick``) run on their smallest inputs too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from casadi_uav.solution import STATUSES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Wall-time cap of each subprocess, s (a hang fails the test instead of blocking the run).
SUBPROCESS_TIMEOUT = 900
#: Benchmarks of the quick run (every benchmark at its smallest size).
EXPECTED_BENCHMARKS = 11
#: Seeds of ``quality.py --quick``.
QUICK_QUALITY_SEEDS = 3
#: Seeds of ``factors.py --quick`` (N = 8).
QUICK_FACTOR_SEEDS = 2


def _run(args: list[str], tmp_path) -> subprocess.CompletedProcess:
    env = dict(os.environ, CASADI_UAV_BENCH_QUICK="1", MPLBACKEND="Agg",
               OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT)


def _quick_study(name: str, tmp_path) -> dict:
    """Run ``benchmarks/<name>.py --quick --out <tmp>/<name>``; its JSON output (exit 0)."""
    proc = _run([os.path.join("benchmarks", f"{name}.py"), "--quick", "--out",
                 str(tmp_path / name)], tmp_path)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    return json.loads((tmp_path / f"{name}.json").read_text())


@pytest.mark.slow
def test_benchmarks_and_doc_at_smallest_size(tmp_path):
    results = tmp_path / "bench.json"
    proc = _run(["-m", "pytest", "benchmarks", "-q", "-p", "no:cacheprovider",
                 f"--benchmark-json={results}"], tmp_path)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert f"{EXPECTED_BENCHMARKS} passed" in proc.stdout, proc.stdout[-2000:]
    data = json.loads(results.read_text())
    kinds = {b["extra_info"].get("kind") for b in data["benchmarks"]}
    assert {"build", "cold_solve", "warm_step", "solve_N", "solve_large", "sca",
            "joint_e2e", "variant"} <= kinds
    doc = tmp_path / "performance.md"
    notes = tmp_path / "notes.md"
    notes.write_text("## Hand-written notes\n")  # replaces the default profile notes
    proc = _run([os.path.join("benchmarks", "make_performance_doc.py"), str(results),
                 "--out", str(doc), "--append", str(notes), "--quality", ""], tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    text = doc.read_text()
    for heading in ("## Paper size", "## Scaling in N", "## Larger arrays", "## Variants",
                    "### Where the time goes", "## Hand-written notes"):
        assert heading in text
    assert (tmp_path / "performance_scaling.png").exists()


@pytest.mark.slow
def test_quality_study_quick(tmp_path):
    data = _quick_study("quality", tmp_path)
    assert len(data["rows"]) == QUICK_QUALITY_SEEDS
    assert data["summary"]["targets_met"] is True
    assert data["summary"]["single_success"] == QUICK_QUALITY_SEEDS
    doc = tmp_path / "performance.md"
    results = tmp_path / "empty.json"
    results.write_text(json.dumps({"benchmarks": []}))
    proc = _run([os.path.join("benchmarks", "make_performance_doc.py"), str(results),
                 "--out", str(doc), "--no-plot", "--append", "",
                 "--quality", str(tmp_path / "quality.json")],
                tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "## Quality at paper size" in doc.read_text()


@pytest.mark.slow
def test_factor_study_quick(tmp_path):
    data = _quick_study("factors", tmp_path)
    assert len(data["rows"]) == QUICK_FACTOR_SEEDS
    assert all(r["full_ok"] and r["triangular_ok"] for r in data["rows"])
    # seeds 0 and 1 of the paper size: both factors reach the same optimum
    assert data["summary"][0]["triangular_higher"] == []
    assert data["summary"][0]["triangular_lower"] == []


@pytest.mark.slow
def test_scale_and_joint_vs_sca_studies_quick(tmp_path):
    """benchmarks/scale.py and joint_vs_sca.py at their smallest sizes (whole CLI processes),
    and the doc sections made from their JSON."""
    scale = _quick_study("scale", tmp_path)
    cases = {(r["K"], r["M"], r["N"]) for r in scale["rows"]}
    assert cases == {(4, 4, 8), (4, 4, 16), (16, 16, 2)}
    assert all(r["status"] == "success" and r["feasible"] for r in scale["rows"])
    assert all(r["peak_rss_mb"] > 0 and r["wall"] > 0 for r in scale["rows"])
    assert all(r["load_before"] and r["load_after"] for r in scale["rows"])
    dist = scale["summary"]["distributions"]["4x4x16"]
    assert dist["iterations"]["worst"] == max(r["iterations"] for r in scale["rows"]
                                              if r["N"] == 16)
    # the diagnostic log run repeats the timed solve exactly (the log changes no iterate)
    diagnosed = [r for r in scale["rows"] if r.get("diagnostic")]
    assert {(r["K"], r["N"]) for r in diagnosed} == {(4, 16), (16, 2)}
    assert scale["summary"]["diagnostics_match"] is True
    for r in diagnosed:
        first = r["diagnostic"]["first_within_0.001"]
        assert first is not None and first <= r["diagnostic"]["first_within_0.0001"]
        assert first <= r["iterations"]
    vs = _quick_study("joint_vs_sca", tmp_path)
    (row,) = vs["rows"]
    assert row["joint"]["status"] == "success" and row["sca"]["feasible"]
    # the joint NLP is never above the SCA at paper size (tests/test_sca.py measures the gap)
    assert row["gap"] >= 0.0
    cost = row["sca"]["cost_per_solve"]["loop1"]
    assert cost["later_compile"] < cost["first_compile"]  # DPP: no re-canonicalisation
    # --resume keeps the size already in the file: nothing is solved again
    proc = _run([os.path.join("benchmarks", "joint_vs_sca.py"), "--quick", "--resume",
                 "--out", str(tmp_path / "joint_vs_sca")], tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "(resumed)" in proc.stdout
    assert json.loads((tmp_path / "joint_vs_sca.json").read_text())["rows"] == vs["rows"]
    doc = tmp_path / "performance.md"
    results = tmp_path / "empty.json"
    results.write_text(json.dumps({"benchmarks": []}))
    proc = _run([os.path.join("benchmarks", "make_performance_doc.py"), str(results),
                 "--out", str(doc), "--append", "", "--quality", "",
                 "--scale", str(tmp_path / "scale.json"),
                 "--joint-vs-sca", str(tmp_path / "joint_vs_sca.json")], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = doc.read_text()
    for heading in ("## Targets as the problem grows", "## Scaling in N, whole process",
                    "## Joint vs SCA as the problem grows"):
        assert heading in text
    assert (tmp_path / "performance_joint_vs_sca.png").exists()


@pytest.mark.slow
def test_small_noise_study_quick(tmp_path):
    (row,) = _quick_study("small_noise", tmp_path)["rows"]
    assert row["sigma2"] == 1e-8 and row["seed"] == 0
    assert row["status"] == "success" and row["feasible"]  # e9ef161: "feasible" at 0.328 J
    assert row["energy"] <= row["propulsion"] * (1 + 1e-4)


@pytest.mark.slow
def test_range_corners_quick(tmp_path):
    """benchmarks/ranges.py --quick: four corners, each a whole `casadi-uav solve` process."""
    data = _quick_study("ranges", tmp_path)
    rows = {r["corner"]: r for r in data["rows"]}
    assert list(rows) == ["T_low", "kappa_high", "harvester.a_high", "H_si_low"]
    for row in rows.values():
        assert row["wall"] > 0 and not row["timed_out"] and row["exit"] in (0, 1)
        assert row["status"] in STATUSES and isinstance(row["warnings"], int)
        assert (row["exit"] == 0) == (row["status"] in ("success", "feasible"))
    # known answers: T = 1 ms cannot deliver 256 bit (certified), the others can
    assert rows["T_low"]["status"] == "infeasible" and rows["T_low"]["iterations"] == 0
    assert rows["kappa_high"]["feasible"] and rows["H_si_low"]["feasible"]
    assert data["machine"]["cpus"] >= 1
