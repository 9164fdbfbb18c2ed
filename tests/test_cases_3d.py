"""The beam and 3D cases: build, run coarse variants, run through the CLI, open in ParaView;
3D case-format validation (one-line CaseErrors naming key and value)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _builders import support

from pldem import cli
from pldem.case import CaseError, build_setup, load_case, parse_case

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"
NEW = ("notched_beam_3pb", "notched_beam_3pb_3d", "plate_through_crack_3d")
# Coarse spacings at which every notch, crack and support region still selects what it
# should (x = 50 must be a site for the notch and the load; y = 19 must fall between layers).
COARSE = {"notched_beam_3pb": 2.0, "notched_beam_3pb_3d": 2.5, "plate_through_crack_3d": 4.0}
CHECK = ROOT / "tests" / "paraview_check.py"


def variant(name: str, spacing: float | None = None, steps: int | None = None, every=None) -> str:
    """The shipped case text with spacing/steps/output.every replaced (text edits)."""
    text = (CASES / f"{name}.toml").read_text()
    for key, value in (("spacing", spacing), ("steps", steps), ("every", every)):
        if value is not None:
            text, count = re.subn(rf"(?m)^{key} = [0-9.eE+-]+", f"{key} = {value}", text)
            assert count == 1, key
    return text


def run(text: str, name: str, k: int | None = None):
    setup = build_setup(parse_case(text, f"{name}.toml"))
    factors = setup.load_factors if k is None else setup.load_factors[:k]
    runner = setup.make_runner(factors)
    records = runner.run()
    assert len(records) == factors.size, runner.stopped_reason
    return setup, records


# -- shipped cases at full resolution: what they build -----------------------------------
def test_beam_2d_builds_the_documented_model():
    setup = build_setup(load_case(CASES / "notched_beam_3pb.toml"))
    m = setup.model
    assert m.dim == 2 and m.particles.count == 101 * 21 - 6  # the notch removes 6 sites
    x = m.particles.positions
    assert not np.any((np.abs(x[:, 0] - 50.0) < 0.1) & (x[:, 1] < 6.0))
    sets = {s.name: s for s in m.constraints}
    assert sets["pin"].indices.size == 3 and sets["pin"].components == (0, 1)
    assert sets["roller"].indices.size == 3 and sets["roller"].components == (1,)
    assert sets["load"].indices.size == 3 and sets["load"].values == (-0.04,)
    assert np.all(x[sets["load"].indices, 1] == 20.0)
    assert setup.loaded_set == "load" and setup.loaded_component == 1
    # bonds across the slot are contact-only: none between x < 50 and x > 50 below y = 6
    i, j = m.pairs.i[m.pairs.bonded], m.pairs.j[m.pairs.bonded]
    left, right = x[i, 0] < 50, x[j, 0] > 50
    low = (x[i, 1] < 5.5) & (x[j, 1] < 5.5)
    assert not np.any(left & right & low)


def test_beam_3d_builds_the_documented_model():
    setup = build_setup(load_case(CASES / "notched_beam_3pb_3d.toml"))
    m = setup.model
    assert m.dim == 3 and m.particles.count == 51 * 11 * 3 - 9
    assert m.particles.arrangement == "simple_cubic"
    sets = {s.name: s for s in m.constraints}
    assert sets["pin"].indices.size == 2 * 3 and sets["pin"].components == (0, 1, 2)
    assert sets["roller"].indices.size == 2 * 3
    assert sets["load"].indices.size == 3  # the top line at x = 50, every z
    assert setup.calibration.youngs_modulus == 2.0e4 and setup.loaded_component == 1


def test_plate_3d_crack_cuts_exactly_the_bonds_through_it():
    setup = build_setup(load_case(CASES / "plate_through_crack_3d.toml"))
    m = setup.model
    assert m.dim == 3 and m.particles.count == 21 * 21 * 3
    x = m.particles.positions
    p, q = x[m.pairs.i], x[m.pairs.j]
    across = (p[:, 1] < 19) != (q[:, 1] < 19)
    t = (19 - p[:, 1]) / np.where(across, q[:, 1] - p[:, 1], 1.0)
    x_cross = p[:, 0] + t * (q[:, 0] - p[:, 0])
    np.testing.assert_array_equal(m.pairs.bonded, ~(across & (x_cross <= 12.0)))
    assert {s.name for s in m.constraints} == {"bottom", "pin", "top"}
    top = next(s for s in m.constraints if s.name == "top")
    # grips three layers deep, deeper than a bond reaches (2.5 spacings)
    assert top.indices.size == 3 * 21 * 3 and top.components == (0, 1)
    assert np.all(x[top.indices, 1] >= 36.0)


# -- coarse variants through the runner ------------------------------------------------------
@pytest.mark.parametrize("name", NEW)
def test_coarse_variant_runs_its_first_steps(name):
    setup, records = run(variant(name, COARSE[name]), name, k=3)
    r = np.array([rec.reaction for rec in records])
    d = np.array([rec.displacement for rec in records])
    assert np.all(r * d > 0)  # the body resists the prescribed motion
    # nearly linear before cracking (the LJ law softens by a few percent up to here)
    np.testing.assert_allclose(r / d, r[0] / d[0], rtol=0.06)
    assert np.all(np.diff(np.abs(r)) > 0)
    assert records[-1].broken_bonds == 0


def test_beam_2d_and_3d_have_comparable_stiffness():
    """Initial stiffness of the 2D beam (t = 6 mm) and its 3D twin (three 2 mm layers).

    The 3D beam is softer by its two surface layers (a third of their stiffness is
    missing, tests/test_verification_3d.py), ~0.65 layer of three, and coarser: its
    measured stiffness is 77% of the 2D one.  Accepted band: 65% to 90%.
    """
    _, r2 = run(variant("notched_beam_3pb"), "b2", k=1)
    _, r3 = run(variant("notched_beam_3pb_3d"), "b3", k=1)
    k2 = r2[0].reaction / r2[0].displacement
    k3 = r3[0].reaction / r3[0].displacement
    assert 0.65 < k3 / k2 < 0.90


def test_coarse_beam_3d_cracks_and_softens_within_its_history():
    """The crack runs up from the notch: the load passes its peak and drops (by 17% at the
    end of the history on the coarse 2.5 mm variant)."""
    _, records = run(variant("notched_beam_3pb_3d", COARSE["notched_beam_3pb_3d"]), "beam")
    force = np.array([-rec.reaction for rec in records])
    assert records[-1].broken_bonds > 0
    assert np.argmax(force) < force.size - 1 and force[-1] < 0.9 * force.max()


def test_plate_3d_coarse_breaks_the_ligament():
    _, records = run(variant("plate_through_crack_3d", 4.0), "plate")
    peak = max(rec.reaction for rec in records)
    assert records[-1].broken_bonds > 0 and records[-1].reaction < 0.2 * peak


# -- CLI and ParaView ----------------------------------------------------------------------------
def paraview() -> list[str]:
    missing = [tool for tool in ("pvpython", "xvfb-run") if shutil.which(tool) is None]
    if missing:
        message = f"{' and '.join(missing)} not found (apt-get install paraview xvfb)"
        if os.environ.get("PLDEM_ALLOW_NO_PARAVIEW") == "1":
            pytest.skip(message)
        pytest.fail(message)
    return ["xvfb-run", "-a", "pvpython", str(CHECK)]


@pytest.mark.parametrize("name", NEW)
def test_cli_runs_the_case_and_paraview_opens_it(name, tmp_path):
    command = paraview()
    case = tmp_path / f"{name}.toml"
    case.write_text(variant(name, COARSE[name], steps=4, every=2))
    out = tmp_path / "out"
    assert cli.main(["run", str(case), "-o", str(out), "--quiet"]) == 0
    for f in ("result.pvd", "history.csv", "case.toml", "checkpoint.npz"):
        assert (out / f).is_file(), f
    count = build_setup(load_case(case)).model.particles.count
    png = tmp_path / "last.png"
    cmd = [*command, str(out), str(png), "--points", str(count), "--size", "400", "300"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if res.returncode != 0 and "paraview_check: FAILED" not in res.stderr:
        # Xvfb (xvfb-run -a) can lose a race for a display with other test processes on a
        # shared machine; that is not a finding about the output, so try once more.
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "paraview_check: OK" in res.stdout
    assert png.is_file() and png.stat().st_size > 2000


# -- 3D case-format validation ---------------------------------------------------------------
BASE_3D = (
    """
[material]
E = 2.0e4
tensile_strength = 5.0

[particles]
spacing = 1.0

[geometry]
dim = 3
lower = [0.0, 0.0, 0.0]
upper = [4.0, 8.0, 3.0]

"""
    + support("bottom", "xyz")
    + "\n"
    + support("top", uy=0.001)
)

BASE_2D = (
    BASE_3D.replace("dim = 3\n", "")
    .replace(
        "lower = [0.0, 0.0, 0.0]\nupper = [4.0, 8.0, 3.0]", "lower = [0.0, 0.0]\nupper = [4.0, 8.0]"
    )
    .replace('fixed = ["x", "y", "z"]', 'fixed = ["x", "y"]')
)


def test_3d_base_builds_with_defaults():
    case = parse_case(BASE_3D)
    assert case.data["particles"]["arrangement"] == "simple_cubic"
    assert case.geometry.dim == 3 and case.geometry.size == (4.0, 8.0, 3.0)
    setup = build_setup(case)
    assert setup.model.particles.count == 5 * 9 * 4
    assert build_setup(parse_case(BASE_2D)).model.particles.count == 5 * 9


def test_3d_faces_edges_corners_and_boxes():
    text = BASE_3D + "".join(
        "\n" + support(n, "z", region=r)
        for n, r in (
            ("front", "front"),
            ("back", "back"),
            ("edge", "left_front"),
            ("corner", "top_right_front"),
            ("box", "{ xmin = 1.0, xmax = 2.0, zmin = 1.0, zmax = 1.0 }"),
        )
    )
    setup = build_setup(parse_case(text))
    sets = {s.name: s for s in setup.model.constraints}
    x = setup.model.particles.positions
    np.testing.assert_array_equal(np.unique(x[sets["front"].indices, 2]), [3.0])
    np.testing.assert_array_equal(np.unique(x[sets["back"].indices, 2]), [0.0])
    assert sets["front"].indices.size == 5 * 9
    edge = x[sets["edge"].indices]
    assert edge.shape[0] == 9 and np.all(edge[:, 0] == 0) and np.all(edge[:, 2] == 3)
    np.testing.assert_array_equal(x[sets["corner"].indices], [[4.0, 8.0, 3.0]])
    box = x[sets["box"].indices]
    assert box.shape[0] == 2 * 9 and np.all(box[:, 2] == 1.0)


def test_3d_notches_and_spherical_hole_remove_and_cut():
    text = BASE_3D.replace("upper = [4.0, 8.0, 3.0]", "upper = [8.0, 8.0, 4.0]") + (
        "\n[[geometry.holes]]\ncenter = [2.0, 4.0, 2.0]\nradius = 1.2\n"
        "\n[[geometry.notches]]\nlower = [5.5, -1.0, -1.0]\nupper = [6.5, 2.5, 5.0]\n"
        "\n[[geometry.notches]]\n"
        "vertices = [[6.5, 5.5, 1.5], [8.5, 5.5, 1.5], [6.5, 7.5, 1.5], [6.5, 5.5, 3.5]]\n"
    )
    setup = build_setup(parse_case(text))
    x = setup.model.particles.positions
    full = 9 * 9 * 5
    hole = 7  # the centre and its 6 nearest neighbours (distance 1 < 1.2)
    slot = 1 * 3 * 5  # x = 6, y = 0, 1, 2, every z
    tet = 1  # only (7, 6, 2) is inside the tetrahedron
    assert setup.model.particles.count == full - hole - slot - tet
    assert not np.any(np.all(np.isclose(x, [7.0, 6.0, 2.0]), axis=1))
    # bonds through the box notch are contact-only: none from x < 6 to x > 6 at y <= 2
    pairs = setup.model.pairs
    p, q = x[pairs.i], x[pairs.j]
    through = (p[:, 0] < 6) & (q[:, 0] > 6) & (p[:, 1] <= 2) & (q[:, 1] <= 2)
    assert through.any() and not pairs.bonded[through].any()
    assert np.linalg.norm(x - [2, 4, 2], axis=1).min() > 1.2


@pytest.mark.parametrize(
    ("edit", "key", "reason"),
    [
        (("upper = [4.0, 8.0, 3.0]", "upper = [4.0, 8.0]"), "geometry.upper", "3 coordinates"),
        (
            (
                "[[supports]]",
                "[[geometry.cracks]]\nvertices = [[0, 4, 0], [4, 4, 0], [4, 4.5, 3], "
                "[0, 3, 3]]\n\n[[supports]]",
            ),
            "geometry.cracks[0].vertices",
            "not planar",
        ),
        (
            ("[[supports]]", "[[geometry.cracks]]\nstart = [0, 4]\nend = [4, 4]\n\n[[supports]]"),
            "geometry.cracks[0].start",
            "planar polygon",
        ),
        (
            ("spacing = 1.0", 'arrangement = "square"\nspacing = 1.0'),
            "particles.arrangement",
            "not a 3D lattice",
        ),
        (
            ("lower = [0.0, 0.0, 0.0]\nupper = [4.0, 8.0, 3.0]", "width = 4.0\nheight = 8.0"),
            "geometry.width",
            "lower/upper",
        ),
        (('fixed = ["x", "y", "z"]', 'fixed = ["y"]'), "supports", "free to"),
        (
            (
                "[[supports]]",
                "[[geometry.notches]]\nvertices = [[1, 1, 1], [2, 1, 1], [1, 2, 1], "
                "[2, 2, 1]]\n\n[[supports]]",
            ),
            "geometry.notches[0].vertices",
            "convex body",
        ),
        (
            (
                "[[supports]]",
                "[[geometry.cracks]]\nvertices = [[0, 40, 0], [4, 40, 0], "
                "[4, 40, 3]]\n\n[[supports]]",
            ),
            "geometry.cracks[0]",
            "cuts no bond",
        ),
    ],
)
def test_3d_bad_input_is_one_line_case_error(edit, key, reason):
    old, new = edit
    text = BASE_3D.replace(old, new, 1)
    assert text != BASE_3D
    with pytest.raises(CaseError) as excinfo:
        build_setup(parse_case(text, "bad.toml"))
    message = str(excinfo.value)
    assert "\n" not in message and message.startswith("bad.toml: ")
    assert excinfo.value.key == key and key in message and reason in message


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('fixed = ["x", "y"]', 'fixed = ["x", "y", "z"]', "supports[0].fixed[2]"),
        (
            "displacement = { y = 0.001 }",
            "displacement = { z = 0.001 }",
            "supports[1].displacement.z",
        ),
        ('region = "bottom"', 'region = "front"', "supports[0].region"),
        ('region = "bottom"', "region = { zmin = 0.0 }", "supports[0].region.zmin"),
        ("spacing = 1.0", 'arrangement = "fcc"\nspacing = 1.0', "particles.arrangement"),
    ],
)
def test_3d_only_keys_are_refused_in_2d(old, new, key):
    text = BASE_2D.replace(old, new, 1)
    assert text != BASE_2D
    with pytest.raises(CaseError) as excinfo:
        parse_case(text)
    assert excinfo.value.key == key and "\n" not in str(excinfo.value)


def test_2d_outline_with_a_hole_and_a_slit():
    text = BASE_2D.replace(
        "lower = [0.0, 0.0]\nupper = [4.0, 8.0]",
        "[[geometry.outline]]\nvertices = [[0, 0], [10, 0], [10, 10], [0, 10]]\n"
        "[[geometry.outline]]\nvertices = [[3.5, 3.5], [6.5, 3.5], [6.5, 6.5], [3.5, 6.5]]\n"
        "[[geometry.outline]]\nvertices = [[-1, 8.4], [5.5, 8.4], [5.5, 8.6], [-1, 8.6]]\n",
    )
    setup = build_setup(parse_case(text))
    x = setup.model.particles.positions
    # boundary sites are in the body; the hole removes 3 x 3; the slit removes no site
    assert setup.model.particles.count == 11 * 11 - 9
    assert not np.any(np.all((x > 3.5) & (x < 6.5), axis=1))
    # the slit (a thin ring) is not bridged: no bond between y = 8 and y = 9 for x < 5.5
    pairs = setup.model.pairs
    p, q = x[pairs.i], x[pairs.j]
    across = ((p[:, 1] < 8.5) != (q[:, 1] < 8.5)) & (np.maximum(p[:, 0], q[:, 0]) < 5.0)
    assert across.any() and not pairs.bonded[across].any()


def test_outline_bonds_like_the_same_rectangle():
    """A rectangle given as an outline is the same body: its boundary sites keep their bonds."""
    rect = build_setup(parse_case(BASE_2D)).model
    text = BASE_2D.replace(
        "lower = [0.0, 0.0]\nupper = [4.0, 8.0]",
        "[[geometry.outline]]\nvertices = [[0, 0], [4, 0], [4, 8], [0, 8]]\n",
    )
    outline = build_setup(parse_case(text)).model
    np.testing.assert_array_equal(outline.particles.positions, rect.particles.positions)
    np.testing.assert_array_equal(outline.pairs.i, rect.pairs.i)
    np.testing.assert_array_equal(outline.pairs.j, rect.pairs.j)
    np.testing.assert_array_equal(outline.pairs.bonded, rect.pairs.bonded)
    assert outline.pairs.bonded.all()


def test_l_outline_cuts_only_bonds_through_the_missing_quadrant():
    text = BASE_2D.replace(
        "lower = [0.0, 0.0]\nupper = [4.0, 8.0]",
        "[[geometry.outline]]\nvertices = [[0, 0], [4, 0], [4, 4], [8, 4], [8, 8], [0, 8]]\n",
    )
    model = build_setup(parse_case(text)).model
    x = model.particles.positions
    p, q = x[model.pairs.i], x[model.pairs.j]
    # a bond leaves the body when a point along it lies in the open quadrant x > 4, y < 4
    t = np.linspace(0.0, 1.0, 101)[:, None, None]
    pts = p[None] + t * (q - p)[None]
    leaves = np.any((pts[..., 0] > 4 + 1e-9) & (pts[..., 1] < 4 - 1e-9), axis=0)
    assert leaves.any() and (~leaves).sum() > 10 * leaves.sum()
    np.testing.assert_array_equal(model.pairs.bonded, ~leaves)


@pytest.mark.parametrize("name", NEW)
def test_info_describes_the_case(name, capsys):
    assert cli.main(["info", str(CASES / f"{name}.toml")]) == 0
    out = capsys.readouterr().out
    if name.endswith("_3d"):
        assert " x 4 mm box" in out and "z = 0" in out
    else:
        assert "100 x 20 mm rectangle" in out
