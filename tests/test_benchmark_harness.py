"""The benchmark harness runs end to end on a small plate (no timing is asserted)."""

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def test_worker_measures_a_small_plate_and_bench_renders_it(tmp_path):
    out = tmp_path / "small.json"
    cmd = [sys.executable, str(BENCH / "_worker.py"), "--size", "2.5e3", "--solvers",
           "cholmod,amg", "--peers", "", "--out", str(out)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    res = json.loads(out.read_text())
    assert "error" not in res, res.get("trace")
    for problem in ("step", "reeq"):
        for name in ("cholmod", "amg"):
            r = res[problem][name]
            assert r["converged"], (problem, name, r)
    assert res["start"] in ("extrapolated", "consistent predictor")
    assert res["sequence"]["steps"] >= 2 and not res["sequence"]["stopped"]
    assert res["sequence"]["cg_iterations_after_first"] >= 0
    assert res["components"]["factor_gflops"] > 0
    saved = tmp_path / "saved.json"
    saved.write_text(json.dumps({"results": [res], "dgemm_gflops": 100.0, "header": "test"}))
    md = tmp_path / "results.md"
    render = [sys.executable, str(BENCH / "bench.py"), "--from-json", str(saved), "--out", str(md)]
    subprocess.run(render, check=True, capture_output=True, text=True, timeout=120)
    text = md.read_text()
    assert "mean step of a run" in text and "pldem Newton + cholmod" in text
    assert "CG its/step, their solves alone" in text


def test_bench_rejects_bad_sizes_with_exit_status_2():
    bad = [sys.executable, str(BENCH / "bench.py"), "--sizes", "4e4,abc"]
    res = subprocess.run(bad, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "--sizes: not a list of numbers: '4e4,abc'" in res.stderr
    assert "Traceback" not in res.stderr


def test_failure_scaling_splits_the_time_of_a_small_plate(tmp_path):
    """benchmarks/failure_scaling.py: a 4 mm plate to failure, its parts within its total."""
    out = tmp_path / "scaling.json"
    cmd = [sys.executable, str(BENCH / "failure_scaling.py"), "--spacings", "4,2", "--steps",
           "20", "--json", str(out)]  # fmt: skip
    res = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=600)
    rows = json.loads(out.read_text())
    assert [r["particles"] for r in rows] == [176, 651]
    for r in rows:
        assert r["broken"] > 0 and r["newton"] > 0 and r["factorizations"] > 0
        parts = r["plain_steps_s"] + r["fracture_steps_s"] + r["output_s"]
        assert abs(parts - r["run_s"]) <= 0.05 * r["run_s"] + 0.05
        assert r["factor_s"] + r["solve_s"] + r["assembly_s"] <= r["run_s"]
    assert "exponent 176 -> 651" in res.stdout
