"""Options declared once: the dataclass field is the schema key, default and Python check."""

from __future__ import annotations

import ast
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from _builders import SMALL_CASE as SMALL

from pldem.case import parse_case
from pldem.case_schema import (
    ABSENT,
    REQUIRED,
    SCHEMA,
    Material,
    OutputOptions,
    Potential,
    markdown_table,
    render_doc,
)
from pldem.equilibrium import NewtonOptions
from pldem.loading import FractureOptions, SteppingOptions
from pldem.options import Options
from pldem.specs import CaseError, Integer, Number, String, StringList, Table

ROOT = Path(__file__).resolve().parents[1]

# option class -> the schema table its keys live in
SECTIONS = {
    Material: ("material",),
    Potential: ("potential",),
    FractureOptions: ("fracture",),
    SteppingOptions: ("loading",),
    NewtonOptions: ("solver", "newton"),
    OutputOptions: ("output",),
}


def schema_table(path: tuple[str, ...]) -> Table:
    table = SCHEMA
    for name in path:
        table = table.keys[name].spec
    return table


@pytest.mark.parametrize("cls", list(SECTIONS), ids=lambda c: c.__name__)
def test_schema_keys_are_the_option_fields(cls):
    """Each case key of an option section is its field's Key, default taken from the field."""
    table = schema_table(SECTIONS[cls])
    keys = cls.keys()
    assert keys and all(table.keys[name] is key for name, key in keys.items())
    for f in dataclasses.fields(cls):
        if f.name not in keys:
            assert f.name not in table.keys  # Python-only fields are not case keys
            continue
        key = keys[f.name]
        if f.default is dataclasses.MISSING:
            assert key.default is REQUIRED
        elif f.default is None:
            assert key.default is ABSENT
        else:
            assert key.default == f.default
    if cls is not SteppingOptions:  # [loading] also has steps, load_factors, ...
        assert set(table.keys) == set(keys)


def test_python_only_field_is_not_a_case_key():
    assert "max_event_iterations" not in SteppingOptions.keys()
    assert SteppingOptions(max_event_iterations=3).max_event_iterations == 3
    with pytest.raises(CaseError, match="unknown key 'loading.max_event_iterations'"):
        parse_case(SMALL + "\n[loading]\nmax_event_iterations = 3\n")


def test_case_defaults_are_the_python_defaults():
    case = parse_case(SMALL)
    assert case.solver.newton == NewtonOptions()
    assert case.fracture == FractureOptions()
    assert case.loading.stepping == SteppingOptions()
    assert case.potential == Potential()
    assert case.material == Material(E=2e4, tensile_strength=5.0)
    assert case.output == OutputOptions("out/case")


def test_case_values_reach_the_options_by_keyword():
    text = SMALL + (
        "\n[solver.newton]\nrtol = 1e-9\nmax_line_search = 7\nforcing = 'exact'\ninertia = true\n"
        "\n[fracture]\nstrategy = 'all'\nbatch_tolerance = 0\n"
        "\n[loading]\nmode = 'event'\nevent_tolerance = 0.01\nmax_cutbacks = 3\n"
        "\n[potential]\nn = 3\ncontact = false\n"
    )
    case = parse_case(text)
    assert case.solver.newton == NewtonOptions(
        rtol=1e-9, max_line_search=7, forcing="exact", inertia=True
    )
    assert case.fracture == FractureOptions(strategy="all", batch_tolerance=0.0)
    assert case.loading.stepping == SteppingOptions(3, "event", 0.01)
    assert case.potential == Potential(n=3.0, contact=False)


@pytest.mark.parametrize(
    ("cls", "kwargs", "message"),
    [
        (NewtonOptions, {"rtol": 2.0}, "rtol = 2.0: must be < 1"),
        (NewtonOptions, {"utol": 0.0}, "utol = 0.0: must be > 0"),
        (NewtonOptions, {"max_iterations": 2.5}, "max_iterations = 2.5: expected an integer"),
        (NewtonOptions, {"tangent": "x"}, "tangent = 'x': unknown value; choose one of exact"),
        (NewtonOptions, {"forcing": "lazy"}, "forcing = 'lazy': unknown value"),
        (NewtonOptions, {"inertia": 1}, "inertia = 1: expected true or false"),
        (FractureOptions, {"max_rounds": 0}, "max_rounds = 0: must be >= 1"),
        (FractureOptions, {"strategy": "some"}, "strategy = 'some': unknown value"),
        (SteppingOptions, {"mode": "y"}, "mode = 'y': unknown value; choose one of fixed, event"),
        (SteppingOptions, {"event_tolerance": 1.0}, "event_tolerance = 1.0: must be < 1"),
        (SteppingOptions, {"max_cutbacks": -1}, "max_cutbacks = -1: must be >= 0"),
        (Potential, {"horizon": float("nan")}, "horizon = nan: must be a number, got NaN"),
        (Material, {"E": -1.0}, "E = -1.0: must be > 0"),
        (OutputOptions, {"directory": ""}, "directory = '': must not be empty"),
    ],
)
def test_python_values_are_checked_by_the_same_spec(cls, kwargs, message):
    with pytest.raises(CaseError) as info:
        cls(**kwargs)
    err = info.value
    assert isinstance(err, ValueError)
    assert str(err).startswith(message) and err.key == next(iter(kwargs))


@pytest.mark.parametrize("cls", list(SECTIONS), ids=lambda c: c.__name__)
def test_case_file_and_python_agree_on_every_value(cls):
    """A value is refused in the case file exactly when the Python constructor refuses it,
    with the same reason; accepted values give the same option object."""
    samples = [0, 1, -1, 2, 0.5, 1e-9, 1e9, 0.0, 1.0, 60, 61, True, "", "exact", "all", "x"]
    prefix = ".".join(SECTIONS[cls])
    required = {"E": 1.0} if cls is Material else {}
    for name, key in cls.keys().items():
        for value in samples:
            try:
                checked = Table({name: key}).check({name: value}, prefix)
            except CaseError as exc:
                with pytest.raises(CaseError) as py:
                    cls(**{**required, name: value})
                assert py.value.reason == exc.reason and exc.key == f"{prefix}.{name}"
                with pytest.raises(CaseError) as data:
                    cls.from_data({**required, name: value}, prefix)
                assert data.value.key == exc.key
                continue
            python = cls(**{**required, name: value})
            assert getattr(python, name) == checked[name]
            assert type(getattr(python, name)) is type(checked[name])  # normalised alike


def test_integers_given_for_floats_are_stored_as_floats():
    opts = FractureOptions(batch_tolerance=0)
    assert opts.batch_tolerance == 0.0 and isinstance(opts.batch_tolerance, float)
    assert repr(opts) == repr(parse_case(SMALL + "\n[fracture]\nbatch_tolerance = 0\n").fracture)
    assert dataclasses.replace(NewtonOptions(), rtol=1e-12).rtol == 1e-12
    with pytest.raises(CaseError, match="rtol"):
        dataclasses.replace(NewtonOptions(), rtol=-1e-12)


def test_options_reprs_are_unchanged():
    """The run fingerprint of a checkpoint (pldem.session.run_options) is the options' repr."""
    assert repr(NewtonOptions()) == (
        "NewtonOptions(rtol=1e-08, utol=1e-06, max_iterations=100, max_line_search=30, "
        "tangent='exact', inertia=False, forcing='adaptive')"
    )
    assert repr(FractureOptions()) == (
        "FractureOptions(enabled=True, strategy='critical', batch_tolerance=0.01, max_rounds=2000)"
    )
    assert repr(SteppingOptions()) == (
        "SteppingOptions(max_cutbacks=8, mode='fixed', event_tolerance=0.001, "
        "max_event_iterations=40)"
    )


def test_option_classes_derive_from_options():
    assert all(issubclass(cls, Options) for cls in SECTIONS)


# -- value specs -------------------------------------------------------------------
def test_spec_descriptions():
    assert Number(0.0, open_low=True).describe() == "float > 0"
    assert Number(0.0, 1.0, open_low=True, open_high=True).describe() == "float in (0, 1)"
    assert Number(0.0, 1.0, open_high=True).describe() == "float in [0, 1)"
    assert Number(0.5, 12.0).describe() == "float in [0.5, 12]"
    assert Number().describe() == "float"
    assert Integer(1).describe() == "integer >= 1"
    assert Integer(1, 1_000_000).describe() == "integer in [1, 1000000]"
    assert Integer(2, 3).describe() == "integer 2 or 3"
    assert String(("fill", "cells")).describe() == '`"fill"` | `"cells"`'
    assert String(nonempty=True).describe() == "non-empty string"
    assert StringList(("x", "y")).describe() == 'array of distinct `"x"` | `"y"`'


def test_specs_module_imports_nothing_of_pldem():
    tree = ast.parse((ROOT / "pldem" / "specs.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0 and not (node.module or "").startswith("pldem")
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("pldem") for a in node.names)


def test_engine_options_import_without_the_case_schema():
    code = (
        "import sys, pldem.equilibrium, pldem.loading; "
        "assert 'pldem.case_schema' not in sys.modules and 'pldem.case' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


# -- generated documentation -------------------------------------------------------
DOC = ROOT / "docs" / "case-format.md"


def test_case_format_tables_are_generated_from_the_schema():
    """The committed key tables equal the regenerated ones (docs cannot drift)."""
    text = DOC.read_text()
    assert render_doc(text) == text, "run: python -m pldem.case_schema --write docs/case-format.md"
    for section in SCHEMA.keys:  # every section has its generated table
        brackets = ("[[", "]]") if section in ("supports", "forces", "rigid_bodies") else ("[", "]")
        marker = f"<!-- generated from pldem.case_schema: {brackets[0]}{section}{brackets[1]} -->"
        assert text.count(marker) == 1
        assert markdown_table(section) in text


def test_markdown_table_rows():
    table = markdown_table("solver").splitlines()
    assert table[0] == "| key | type | default | unit | meaning |"
    row = next(r for r in table if r.startswith("| `solver.newton.rtol` |"))
    assert row == (
        "| `solver.newton.rtol` | float in (0, 1) | `1e-8` | - | residual tolerance relative to "
        "the reaction scale |"
    )
    row = next(r for r in table if r.startswith("| `solver.newton.tangent` |"))
    assert '`"exact"` \\| `"clipped"` | `"exact"` | |' in row
    material = markdown_table("material")
    assert "| required unless `fracture_energy` |" in material


def test_regenerating_keeps_the_prose(tmp_path):
    stale = tmp_path / "doc.md"
    stale.write_text(
        "intro\n<!-- generated from pldem.case_schema: [output] -->\n| old |\n<!-- end -->\noutro\n"
    )
    from pldem.case_schema import main

    assert main(["--check", str(stale)]) == 1
    assert main(["--write", str(stale)]) == 0
    text = stale.read_text()
    assert text.startswith("intro\n<!-- generated") and text.endswith("<!-- end -->\noutro\n")
    assert "| old |" not in text and markdown_table("output") in text
    assert main(["--check", str(stale)]) == 0
