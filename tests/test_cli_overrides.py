"""Case overrides: `pldem run/info --set KEY=VALUE`, the effective case, `load_case`, `sweep`."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import pytest
from _runs import coarse_case_text, write_case

import pldem
from pldem.case import CaseError
from pldem.cli import info as info_cli
from pldem.cli import run as run_cli
from pldem.cli import sweep as sweep_cli
from pldem.cli.sweep import grid, split_values
from pldem.output import read_csv_columns
from pldem.overrides import apply_overrides, parse_assignment, toml_document

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
UNIAXIAL = ROOT / "cases" / "uniaxial_plate.toml"


def _run(args: list[str]) -> int:
    return run_cli.main([*args, "-q"])


def _first_reaction(out: Path) -> float:
    return float(read_csv_columns(out / "history.csv")["reaction"][1])


@pytest.fixture(scope="module")
def uniaxial_runs(tmp_path_factory):
    """The linear uniaxial plate (one step) as is and with E and tensile strength doubled."""
    base = tmp_path_factory.mktemp("overrides")
    plain, doubled = base / "plain", base / "doubled"
    assert _run([str(UNIAXIAL), "-o", str(plain), "--set", "loading.steps=1"]) == 0
    sets = ["--set", "loading.steps=1", "--set", "material.E=4e4"]
    sets += ["--set", "material.tensile_strength=10.0"]
    assert _run([str(UNIAXIAL), "-o", str(doubled), *sets]) == 0
    return base, plain, doubled


def test_set_doubling_e_doubles_the_linear_reaction(uniaxial_runs):
    _, plain, doubled = uniaxial_runs
    r1, r2 = _first_reaction(plain), _first_reaction(doubled)
    assert r1 != 0.0
    assert r2 == pytest.approx(2.0 * r1, rel=1e-9, abs=0.0)
    assert len(read_csv_columns(plain / "history.csv")["step"]) == 2  # steps = 1 applied


def test_recorded_case_is_the_effective_case(uniaxial_runs):
    _, plain, doubled = uniaxial_runs
    text = (doubled / "case.toml").read_text()
    first = text.splitlines()[0]
    assert first.startswith("# effective case: ")
    assert "--set loading.steps=1 --set material.E=40000.0" in first
    doc = tomllib.loads(text)
    assert doc["material"]["E"] == 4e4 and doc["loading"]["steps"] == 1
    original = tomllib.loads(UNIAXIAL.read_text())
    expected = apply_overrides(
        original,
        {"loading.steps": 1, "material.E": 4e4, "material.tensile_strength": 10.0},
    )
    assert doc == expected


def test_recorded_case_reproduces_the_history(uniaxial_runs):
    base, _, doubled = uniaxial_runs
    again = base / "again"
    assert _run([str(doubled / "case.toml"), "-o", str(again)]) == 0
    assert (again / "history.csv").read_bytes() == (doubled / "history.csv").read_bytes()
    # a run of the recorded case records it verbatim (no overrides this time)
    assert (again / "case.toml").read_text() == (doubled / "case.toml").read_text()


@pytest.mark.parametrize(
    ("setting", "named"),
    [
        ("material.E=-1", "material.E = -1"),
        ("material.Ee=3", "material.Ee"),
        ("loading.steps=many", "loading.steps = 'many'"),
        ("supports[7].name=x", "supports[7].name = 'x'"),
        ("supports.name=x", "supports.name = 'x'"),
        ("material.E.x=1", "material.E.x = 1"),
        ("material.E=[1", "material.E = '[1'"),
        ("material", "'material'"),
        ("material..E=1", "material..E = '1'"),
    ],
)
def test_bad_override_is_one_line_exit_2(tmp_path, capsys, setting, named):
    out = tmp_path / "out"
    assert _run([str(UNIAXIAL), "-o", str(out), "--set", setting]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pldem: error: "), err
    assert named in err[0]
    assert not out.exists()  # nothing written
    assert info_cli.main([str(UNIAXIAL), "--set", setting]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0]


def test_bad_override_error_matches_the_files(tmp_path, capsys):
    """An overridden value is validated exactly like the same value in the file."""
    edited = tmp_path / "uniaxial_plate.toml"
    edited.write_text(UNIAXIAL.read_text().replace("E = 2.0e4", "E = -1"))
    assert info_cli.main([str(edited)]) == 2
    from_file = capsys.readouterr().err.strip()
    copy = tmp_path / "copy" / "uniaxial_plate.toml"
    copy.parent.mkdir()
    copy.write_text(UNIAXIAL.read_text())
    assert info_cli.main([str(copy), "--set", "material.E=-1"]) == 2
    from_set = capsys.readouterr().err.strip()
    assert from_set.replace(str(copy), "X") == from_file.replace(str(edited), "X")


def test_info_shows_the_override(capsys):
    assert info_cli.main([str(UNIAXIAL), "--set", "loading.steps=7"]) == 0
    assert "7" in capsys.readouterr().out


def test_parse_assignment_values():
    assert parse_assignment("material.E=3e4") == ("material.E", 30000.0)
    assert parse_assignment("loading.steps = 200") == ("loading.steps", 200)
    assert parse_assignment("solver.linear=amg") == ("solver.linear", "amg")
    assert parse_assignment('solver.linear="amg"') == ("solver.linear", "amg")
    assert parse_assignment("output.directory=out/run1") == ("output.directory", "out/run1")
    assert parse_assignment("a.b=[1, 2]") == ("a.b", [1, 2])
    assert parse_assignment("a.b={ y = 0.2 }") == ("a.b", {"y": 0.2})
    assert parse_assignment("fracture.enabled=false") == ("fracture.enabled", False)


def test_override_of_an_array_of_tables_entry():
    case = pldem.load_case(
        UNIAXIAL, {"supports[2].displacement.y": 8e-5, "solver.newton.rtol": 1e-9}
    )
    assert case.supports[2].components == (1,) and case.supports[2].values == (8e-5,)
    assert case.solver.newton.rtol == 1e-9  # a table the file leaves out is created


def test_toml_document_round_trips_the_shipped_cases():
    for path in sorted((ROOT / "cases").glob("*.toml")):
        doc = tomllib.loads(path.read_text())
        assert tomllib.loads(toml_document(doc)) == doc, path.name


def _with_directory(text: str) -> str:
    return text.replace("[output]", '[output]\ndirectory = "out/fixed"', 1)


def test_load_case_from_path_string_and_dict_agree(tmp_path):
    text = _with_directory(coarse_case_text(steps=3))
    path = tmp_path / "coarse.toml"
    path.write_text(text)
    overrides = {"material.E": 3e4, "loading.steps": 4}
    cases = [
        pldem.load_case(path, overrides),
        pldem.load_case(str(path), overrides),
        pldem.load_case(text, overrides),
        pldem.load_case(tomllib.loads(text), overrides),
    ]
    for case in cases:
        assert case.data == cases[0].data
        assert case.material.E == 3e4 and len(case.loading.load_factors) == 4
        assert case.overrides == (("material.E", 3e4), ("loading.steps", 4))
    assert pldem.load_case(path).data == pldem.load_case(tomllib.loads(text)).data
    assert pldem.load_case(text).text == text  # without overrides: the text as given
    # the effective text reads back as the same case
    assert pldem.load_case(cases[2].text).data == cases[2].data
    with pytest.raises(CaseError, match="material.E = -1"):
        pldem.load_case(tomllib.loads(text), {"material.E": -1})


def test_resume_checks_the_overrides(tmp_path, capsys):
    case = write_case(tmp_path, steps=6)
    out = tmp_path / "out"
    sets = ["--set", "material.E=3e4"]

    def stop(rec, state):
        if rec.step == 2:
            raise KeyboardInterrupt

    assert run_cli.main([str(case), "-o", str(out), "-q", *sets], step_hook=stop) == 130
    capsys.readouterr()
    # other overrides, or none, are refused with one line
    for args in (
        [str(case), "--set", "material.E=4e4"],
        [str(case)],
        ["--set", "material.E=4e4"],
        ["--set", "loading.steps=7"],
    ):
        assert _run([*args, "-o", str(out), "--resume"]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        # loading.steps=7 is no extension of the 6 steps (tests/test_workflow.py)
        assert len(err) == 1 and ("differs from" in err[0] or "does not pass" in err[0]), err
    # the same overrides (with the case, or alone) continue the run
    assert _run([str(case), "-o", str(out), "--resume", "--set", "material.E=30000"]) == 0
    reference = tmp_path / "reference"
    assert _run([str(case), "-o", str(reference), *sets]) == 0
    h = (out / "history.csv").read_bytes()
    assert h == (reference / "history.csv").read_bytes()
    assert _run(["-o", str(out), "--resume", *sets]) == 0  # finished: nothing to do


def test_split_values_keeps_nested_commas():
    assert split_values("2e4, 3e4") == ["2e4", "3e4"]
    assert split_values('[1, 2],{ y = 1, x = 2 },"a,b"') == ["[1, 2]", "{ y = 1, x = 2 }", '"a,b"']
    assert grid(["a=1,2", "b=x"]) == [["a=1", "b=x"], ["a=2", "b=x"]]


def test_sweep_runs_the_grid_and_tabulates_it(tmp_path, capsys):
    root = tmp_path / "study"
    sets = ["--set", "material.E=2e4,4e4", "--set", "material.tensile_strength=5,10"]
    args = [str(UNIAXIAL), *sets, "--set", "loading.steps=1", "-o", str(root), "-q"]
    assert sweep_cli.main(args) == 0
    with open(root / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["run"] for r in rows] == ["run000", "run001", "run002", "run003"]
    assert [(r["material.E"], r["material.tensile_strength"]) for r in rows] == [
        ("20000.0", "5"),
        ("20000.0", "10"),
        ("40000.0", "5"),
        ("40000.0", "10"),
    ]
    assert all(r["status"] == "finished" and r["exit_code"] == "0" for r in rows)
    for r in rows:
        out = root / r["run"]
        h = read_csv_columns(out / "history.csv")
        assert float(r["peak_reaction"]) == h["reaction"][1]  # one step: the peak
        assert float(r["peak_displacement"]) == h["displacement"][1]
        assert int(r["broken_bonds"]) == 0
        doc = tomllib.loads((out / "case.toml").read_text())
        assert doc["material"]["E"] == float(r["material.E"])
    # E and strength doubled together: the linear reaction doubles
    assert float(rows[3]["peak_reaction"]) == pytest.approx(2 * float(rows[0]["peak_reaction"]))
    capsys.readouterr()
    assert sweep_cli.main(args) == 2  # the study exists: refused without --force
    assert "--force" in capsys.readouterr().err


def test_sweep_validates_the_grid_before_running(tmp_path, capsys):
    root = tmp_path / "study"
    args = [str(UNIAXIAL), "--set", "material.E=2e4,-1", "-o", str(root), "-q"]
    assert sweep_cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "material.E = -1" in err[0]
    assert not root.exists()
