"""VTU/Exodus conventions of a run's output (docs/output.md, "VTU content" and after).

Points at the reference positions with the displacement as a vector, said in the file; the
broken bonds as line cells with their state at breaking (broken.pvd); the pre-crack counted
in damage; strain_ratio 0 at rest; Exodus II read back with meshio; output.format validated.
"""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from _runs import coarse_case_text

from pldem.bonds import CutCause
from pldem.case import build_setup, load_case
from pldem.cli import plot as plot_cli
from pldem.cli import run as run_cli
from pldem.output import POINTS_NOTE, particle_damage, read_csv_columns, read_pvd

STEPS = 40


def _case(tmp_path, fmt: str) -> str:
    text = coarse_case_text(steps=STEPS, every=10)
    assert text.count("\nevery = 10\n") == 1
    path = tmp_path / "case.toml"
    path.write_text(text.replace("\nevery = 10\n", f"\nevery = 10\nformat = {fmt}\n"))
    return str(path)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    base = tmp_path_factory.mktemp("vtu")
    case = _case(base, '["vtu", "exodus"]')
    out = base / "out"
    assert run_cli.main([case, "-o", str(out), "-q"]) == 0
    setup = build_setup(load_case(case))
    return setup.model, out


def test_points_are_reference_positions_and_the_file_says_so(run):
    model, out = run
    X = model.particles.positions
    for _, name in read_pvd(out / "result.pvd"):
        mesh = meshio.read(out / name)
        np.testing.assert_array_equal(mesh.points[:, :2], X)
        assert f"<!--pldem: {POINTS_NOTE}-->".encode() in (out / name).read_bytes()
    # the deformed shape is X + displacement, once: the last step has moved
    assert np.abs(mesh.point_data["displacement"]).max() > 0


def test_strain_ratio_is_zero_at_rest_and_the_precrack_is_damage(run):
    model, out = run
    first = meshio.read(out / read_pvd(out / "result.pvd")[0][1])
    line = [k for k, c in enumerate(first.cells) if c.type == "line"][0]
    assert np.abs(first.cell_data["strain_ratio"][line]).max() < 1e-9
    # before any bond broke, the particles beside the pre-crack show damage
    cracked = model.pairs.cut_by == CutCause.CRACK
    assert cracked.any()
    beside = np.unique(np.r_[model.pairs.i[cracked], model.pairs.j[cracked]])
    damage = first.point_data["damage"]
    assert np.all(damage[beside] > 0) and np.count_nonzero(damage) == beside.size
    np.testing.assert_array_equal(damage, particle_damage(model, model.pairs.bonded.copy()))


def test_broken_bonds_vtu_holds_the_removals_up_to_each_step(run):
    model, out = run
    rem = read_csv_columns(out / "removals.csv")
    assert rem["step"].size > 0, "the case should break bonds in its steps"
    steps = read_pvd(out / "result.pvd")
    broken = read_pvd(out / "broken.pvd")
    assert [t for t, _ in broken] == [t for t, _ in steps]
    for (_, name), (_, step_name) in zip(broken, steps):
        step = int(step_name.split("_")[-1].split(".")[0])
        mesh = meshio.read(out / name)
        np.testing.assert_array_equal(mesh.points[:, :2], model.particles.positions)
        upto = rem["step"] <= step
        blocks = [c.type for c in mesh.cells]
        assert blocks[0] == "vertex" and len(mesh.cells[0].data) == model.particles.count
        assert np.all(mesh.cell_data["broken_step"][0] == -1)
        if not upto.any():
            assert blocks == ["vertex"]
            continue
        assert blocks == ["vertex", "line"]
        np.testing.assert_array_equal(mesh.cells[1].data, np.c_[rem["i"][upto], rem["j"][upto]])
        cd = {k: v[1] for k, v in mesh.cell_data.items()}
        np.testing.assert_array_equal(cd["broken_step"], rem["step"][upto])
        np.testing.assert_array_equal(cd["bond"], rem["bond"][upto])
        np.testing.assert_array_equal(cd["stretch_ratio"], rem["stretch_ratio"][upto])
        np.testing.assert_allclose(cd["strain_ratio"], rem["strain_ratio"][upto], rtol=1e-14)
    # a removed bond was past its breaking point: both ratios above 1
    assert np.all(rem["stretch_ratio"] > 1.0) and np.all(rem["strain_ratio"] > 1.0)


def test_exodus_round_trip_matches_the_vtu(run):
    model, out = run
    for _, name in read_pvd(out / "result.pvd"):
        exo = out / "exodus" / name.split("/")[-1].replace(".vtu", ".e")
        e, v = meshio.read(exo), meshio.read(out / name)
        np.testing.assert_array_equal(e.points, v.points)
        assert {c.type: len(c.data) for c in e.cells} == {c.type: len(c.data) for c in v.cells}
        for key in ("displacement", "force", "damage", "stress_xx"):
            np.testing.assert_array_equal(e.point_data[key], v.point_data[key])


def test_crack_columns_are_written_documented_and_plotted(run, tmp_path):
    _, out = run
    h = read_csv_columns(out / "history.csv")
    meta = json.loads((out / "history.json").read_text())["history.csv"]["columns"]
    for name in ("crack_length", "crack_area", "crack_tip_x", "crack_tip_y", "energy_release_rate"):
        assert name in h and "undocumented" not in meta[name]["meaning"], name
    assert meta["energy_release_rate"]["unit"] == "N/mm"
    assert h["crack_length"][0] == 0.0 and h["crack_length"][-1] > 0.0
    # the projected extent can shrink when the principal direction turns, but stays within
    # the plate's diagonal plus a spacing
    assert h["crack_length"].max() <= np.hypot(40.0, 60.0) + 2.5
    grown = h["crack_area"] > 0
    np.testing.assert_allclose(
        h["energy_release_rate"][grown], h["dissipated"][grown] / h["crack_area"][grown]
    )
    png = tmp_path / "crack.png"
    assert plot_cli.main([str(out), "--crack", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_vtu_only_writes_no_exodus_and_exodus_only_no_vtu(tmp_path):
    for fmt, vtu, exo in (('"vtu"', True, False), ('"exodus"', False, True)):
        out = tmp_path / fmt.strip('"')
        text = coarse_case_text(steps=2, every=1).replace(
            "\nevery = 1\n", f"\nevery = 1\nformat = {fmt}\n"
        )
        (tmp_path / "c.toml").write_text(text)
        assert run_cli.main([str(tmp_path / "c.toml"), "-o", str(out), "-q"]) == 0
        assert (out / "result.pvd").exists() == vtu and (out / "broken.pvd").exists() == vtu
        assert sorted(p.name for p in (out / "exodus").glob("*.e")) == (
            ["step_00000.e", "step_00001.e", "step_00002.e"] if exo else []
        )


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ('"vtk"', "output.format = 'vtk': unknown value; choose one of vtu, exodus"),
        ('["vtu", "stl"]', "output.format[1] = 'stl': unknown value; choose one of vtu, exodus"),
        ("[]", "output.format = []: name at least one of vtu, exodus"),
        ("3", "output.format = 3: expected a string or array of string"),
    ],
)
def test_bad_output_format_is_one_line_naming_the_choices(tmp_path, capsys, value, needle):
    case = _case(tmp_path, value)
    assert run_cli.main([case, "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
