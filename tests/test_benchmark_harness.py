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
