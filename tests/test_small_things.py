"""Small things of issue 21: units in labels, usage names, warnings, the loaded set."""

from __future__ import annotations

import re

import pytest
from _runs import coarse_case_text

from pldem import cli
from pldem.case import CaseError, build_setup, load_case
from pldem.cli import run as run_cli

DEFAULT_UNIT = re.compile(r"\b(mm|MPa|N)\b")


def _other_units(text: str) -> str:
    for a, b in (('"mm"', '"in"'), ('"N"', '"lbf"'), ('"MPa"', '"psi"')):
        assert a in text
        text = text.replace(a, b, 1)
    return text


@pytest.fixture
def inch_case(tmp_path):
    """The paper plate at spacing 5 mm (read: in) in 2 steps, with [units] in, lbf, psi."""
    text = coarse_case_text(steps=2).replace("spacing = 2.5", "spacing = 5.0")
    path = tmp_path / "inch.toml"
    path.write_text(_other_units(text))
    return path


def test_info_labels_use_the_case_units(inch_case, capsys):
    assert cli.main(["info", str(inch_case)]) == 0
    out = capsys.readouterr().out
    assert "lbf/in" in out and "psi" in out and " in " in out
    assert not DEFAULT_UNIT.findall(out), DEFAULT_UNIT.findall(out)


def test_run_labels_use_the_case_units(inch_case, tmp_path, capsys):
    out = tmp_path / "out"
    assert run_cli.main([str(inch_case), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    summary = err.strip().splitlines()[-1]
    assert re.search(r"peak reaction \S+ lbf at step \d+, final \S+ lbf", summary), summary
    assert all(" lbf " in line for line in err.splitlines() if line.startswith("pldem: step"))
    log = (out / "run.log").read_text()
    assert "lbf/in" in log and "psi" in log and "displacement 0.05 in, reaction" in log
    assert not DEFAULT_UNIT.findall(log), DEFAULT_UNIT.findall(log)


@pytest.mark.parametrize(
    ("argv", "shown"),
    [
        (["sweep", "-o", "x", "--bogus"], "[CASE]"),
        (["plot"], "DIR [DIR ...]"),
        (["run", "--bogus"], "[CASE]"),
        ([], "command [options]"),
    ],
)
def test_usage_names_no_internal_names(argv, shown, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert shown in err, err
    for internal in ("args", "options]", "directories", " case", "command]"):
        if internal == "options]" and argv == []:
            continue  # pldem's own usage: "command [options]" is what it is
        assert internal not in err.replace("[options]", ""), (internal, err)


def test_region_errors_of_a_2d_case_list_2d_names(capsys):
    text = coarse_case_text(steps=2).replace('region = "top"', 'region = "nowhere"', 1)
    with pytest.raises(CaseError) as err:
        load_case(text)
    message = str(err.value)
    assert "bottom_left" in message and "top_right" in message
    assert not re.search(r"front|back|bottom_left_back", message), message


def _crack(text: str, start: str, end: str) -> str:
    text = text.replace("start = [-1.0, 27.3]", f"start = {start}")
    return text.replace("end = [14.0, 32.7]", f"end = {end}")


def test_a_crack_through_particle_centres_is_warned_about(tmp_path, capsys):
    text = coarse_case_text(steps=2)  # spacing 2.5: rows at y = 0, 2.5, ..., 60
    assert build_setup(load_case(text)).notes == ()  # the paper's crack misses the sites
    on_row = _crack(text, "[-1.0, 30.0]", "[15.0, 30.0]")  # through (0, 30) ... (15, 30)
    (note,) = build_setup(load_case(on_row)).notes
    assert note.startswith("geometry.cracks[0] passes through 7 particle centre(s)"), note
    assert build_setup(load_case(_crack(text, "[-1.0, 31.25]", "[15.0, 31.25]"))).notes == ()
    path = tmp_path / "row.toml"
    path.write_text(on_row)
    assert cli.main(["info", str(path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pldem: warning: {note}"]


def test_two_supports_with_the_same_largest_displacement_need_loaded_set(tmp_path, capsys):
    text = coarse_case_text(steps=2)
    assert 'fixed = ["x", "y"]' in text
    tied = text.replace('fixed = ["x", "y"]', 'fixed = ["x"]\ndisplacement = { y = -0.1 }', 1)
    expected = (
        r"loading\.loaded_set: is not given and supports 'bottom', 'top' share the largest "
        r"prescribed displacement \(0\.1\)"
    )
    with pytest.raises(CaseError, match=expected):
        load_case(tied)
    chosen = tied.replace("[loading]", '[loading]\nloaded_set = "top"', 1)
    assert build_setup(load_case(chosen)).loaded_set == "top"
    unequal = text.replace('fixed = ["x", "y"]', 'fixed = ["x"]\ndisplacement = { y = -0.05 }', 1)
    assert build_setup(load_case(unequal)).loaded_set == "top"
    path = tmp_path / "tied.toml"
    path.write_text(tied)
    assert cli.main(["info", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "loading.loaded_set" in err[0]


def test_removals_csv_indexing_is_as_stated(tmp_path):
    """history.json says bond, i, j are 0-based into Model.pairs and the particles: check it."""
    import json

    import numpy as np

    from pldem.output import read_csv_columns

    text = coarse_case_text(steps=2).replace("spacing = 2.5", "spacing = 5.0")
    path = tmp_path / "c.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert run_cli.main([str(path), "-o", str(out), "-q"]) == 0
    meta = json.loads((out / "history.json").read_text())
    assert "0-based" in meta["removals.csv"]["indexing"]
    r = read_csv_columns(out / "removals.csv")
    bond, i, j = (r[k].astype(int) for k in ("bond", "i", "j"))
    assert bond.size > 0
    pairs = build_setup(load_case(path)).model.pairs
    np.testing.assert_array_equal(pairs.i[bond], i)
    np.testing.assert_array_equal(pairs.j[bond], j)


def test_a_3d_crack_polygon_through_particle_centres_is_warned_about():
    """The 3D plate's crack moved from y = 19 (between rows) to the row y = 20."""
    from pathlib import Path

    text = (Path(__file__).parent.parent / "cases" / "plate_through_crack_3d.toml").read_text()
    between = "[[-1.0, 19.0, -1.0], [12.0, 19.0, -1.0], [12.0, 19.0, 5.0], [-1.0, 19.0, 5.0]]"
    assert between in text and build_setup(load_case(text)).notes == ()
    (note,) = build_setup(load_case(text.replace(between, between.replace("19.0", "20.0")))).notes
    # x = 0, 2, ..., 12 in each of the 3 layers z = 0, 2, 4
    assert note.startswith("geometry.cracks[0] passes through 21 particle centre(s)"), note
