"""Property test through the CLI: a mutated case runs cleanly or fails cleanly.

Either ``pldem run`` finishes (exit 0, or 1 when the solver gives up with the
results kept) or it rejects the input with one ``pldem: error:`` line and exit
2 without writing anything; never a traceback.
"""

from __future__ import annotations

import copy

from hypothesis import HealthCheck, given, settings
from test_case_properties import BASE, dumps, mutated

from pldem.cli import main


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
)
@given(mutated())
def test_mutated_case_runs_or_fails_cleanly(tmp_path_factory, capsys, doc):
    doc = copy.deepcopy(doc)
    doc.setdefault("output", {})
    if isinstance(doc["output"], dict):
        doc["output"].pop("directory", None)  # always into a fresh temporary directory
    base = tmp_path_factory.mktemp("prop")
    case = base / "mutated.toml"
    case.write_text(dumps(doc), encoding="utf-8")
    out = base / "out"
    code = main(["run", str(case), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code in (0, 1, 2), (code, err)
    if code == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("pldem: error: "), err
        assert not out.exists()
    else:
        assert (out / "history.csv").is_file()


def test_unmutated_base_case_runs(tmp_path):
    doc = copy.deepcopy(BASE)
    del doc["output"]["directory"]
    case = tmp_path / "base.toml"
    case.write_text(dumps(doc), encoding="utf-8")
    assert main(["run", str(case), "-o", str(tmp_path / "out"), "-q"]) == 0
