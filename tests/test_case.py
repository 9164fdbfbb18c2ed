"""Case files: parsing, defaults, building, shipped cases and the documented format."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from _builders import SMALL_CASE as SMALL

from pldem.bonds import find_pairs
from pldem.case import (
    Case,
    CaseError,
    OutputOptions,
    Setup,
    build_setup,
    default_case,
    default_case_text,
    load_case,
    parse_case,
)
from pldem.case_schema import iter_keys
from pldem.particles import lattice_box

ROOT = Path(__file__).resolve().parents[1]
CASES = sorted((ROOT / "cases").glob("*.toml"))


def coarse(text: str, spacing: float) -> str:
    """The case text with its particle spacing replaced (a coarse variant for fast tests)."""
    new, count = re.subn(r"(?m)^spacing = [0-9.eE+-]+", f"spacing = {spacing}", text)
    assert count == 1
    return new


# -- shipped cases -------------------------------------------------------------
def test_there_are_shipped_cases():
    names = {p.stem for p in CASES}
    for name, test in RUN_IN_FULL.items():  # each run as shipped by the test named
        assert name in names and f"cases/{name}.toml" in (ROOT / test).read_text()
    assert {"cracked_plate", "uniaxial_plate", "plate_with_hole", "edge_crack_tension"} <= names


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_shipped_case_parses_and_builds(path):
    case = load_case(path)
    setup = build_setup(case)
    assert isinstance(setup, Setup)
    assert case.text == path.read_text()
    assert case.output.directory == f"out/{path.stem}"
    assert 0 < setup.model.particles.count <= 5000
    lf = setup.load_factors  # load factors, or openings (mm) under opening control
    final = 1.0 if setup.control is None else case.loading.control.opening
    if setup.dynamics is not None:  # an explicit run: the step numbers of its records
        final = setup.dynamics.n_steps
    assert np.all(np.diff(lf) > 0) and lf[0] > 0 and lf[-1] == pytest.approx(final)
    assert setup.loaded_set in {s.name for s in setup.model.constraints}
    assert case.title


RUN_IN_FULL = {
    "brazilian_disc": "tests/test_rigid.py",
    "granular_packing_compression": "tests/test_granular.py",
}
"""Cases whose geometry is tied to their spacing (the disc's flats are its lattice rows
at 1 mm, the packing's platens nest in its rows), so no coarse copy exists; the test
named runs them as shipped."""


@pytest.mark.parametrize(
    "path", [p for p in CASES if p.stem not in RUN_IN_FULL], ids=lambda p: p.stem
)
def test_coarse_variant_of_shipped_case_runs(path):
    """A coarse copy of every shipped case takes its first load steps through the runner."""
    setup = build_setup(parse_case(coarse(path.read_text(), 2.0), path.name))
    k = min(3, setup.load_factors.size)
    runner = setup.make_runner(setup.load_factors[:k])
    records = runner.run()
    assert len(records) == k, runner.stopped_reason
    # the body resists the prescribed motion: pulled (tension) or pushed (the beams)
    assert records[-1].reaction * records[-1].displacement > 0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "spacing"), [("plate_with_hole", 2.0), ("edge_crack_tension", 1.0)]
)
def test_failure_cases_break_within_their_load_history(name, spacing):
    """The to-failure cases lose (almost) all their load before the last step."""
    text = (ROOT / "cases" / f"{name}.toml").read_text()
    setup = build_setup(parse_case(coarse(text, spacing), name))
    runner = setup.make_runner()
    records = runner.run()
    assert runner.stopped_reason == "" and len(records) == setup.load_factors.size
    peak = max(r.reaction for r in records)
    assert records[-1].reaction < 0.05 * peak
    assert records[-1].broken_bonds > 0


def test_default_case_is_the_shipped_cracked_plate():
    assert default_case_text() == (ROOT / "cases" / "cracked_plate.toml").read_text()
    assert default_case_text() == (ROOT / "pldem" / "data" / "cracked_plate.toml").read_text()


def test_default_case_matches_the_hand_built_plate():
    """The default case builds what the README's Python quickstart builds by hand."""
    case = default_case()
    setup = build_setup(case)
    model = setup.model
    assert model.particles.count == 2501 == 41 * 61
    hand = lattice_box("square", (0, 0), (40, 60), 1.0)
    pairs = find_pairs(hand, 5.0, [np.array([[-1.0, 27.3], [14.0, 32.7]])])
    np.testing.assert_array_equal(model.particles.positions, hand.positions)
    np.testing.assert_array_equal(model.pairs.i, pairs.i)
    np.testing.assert_array_equal(model.pairs.bonded, pairs.bonded)
    sets = {s.name: s for s in model.constraints}
    y = hand.positions[:, 1]
    np.testing.assert_array_equal(sets["bottom"].indices, np.flatnonzero(y < 1e-9))
    np.testing.assert_array_equal(sets["top"].indices, np.flatnonzero(y > 60 - 1e-9))
    assert sets["bottom"].components == (0, 1) and sets["bottom"].values == (0.0, 0.0)
    assert sets["top"].components == (0, 1) and sets["top"].values == (0.0, 0.1)
    assert setup.loaded_set == "top" and setup.loaded_component == 1
    assert setup.load_factors.size == 100
    assert setup.fracture.strategy == "critical" and setup.fracture.enabled
    cal = setup.calibration
    assert cal.youngs_modulus == pytest.approx(2e4) and cal.tensile_strength == 5.0
    assert model.law.K0 == pytest.approx(cal.K0) and model.law.n == 2.0
    assert setup.output == OutputOptions("out/cracked_plate", 1)


def test_uniaxial_plate_is_linear_elastic():
    """The regression case: reaction = E strain x width x thickness up to the boundary layer."""
    setup = build_setup(load_case(ROOT / "cases" / "uniaxial_plate.toml"))
    assert not setup.fracture.enabled
    runner = setup.make_runner()
    records = runner.run()
    assert len(records) == setup.load_factors.size
    f = np.array([r.reaction for r in records])
    # linear to within the curvature of the pair law at 1e-6 of strain (~1e-3 relative)
    assert f / setup.load_factors == pytest.approx(np.full(f.size, f[-1]), rel=5e-3)
    assert f[-1] == pytest.approx(2e4 * 1e-6 * 20 * 1.0, rel=0.05)
    assert records[-1].broken_bonds == 0


# -- parsing and defaults --------------------------------------------------------
def test_defaults_are_filled_in():
    case = parse_case(SMALL, "cases/small.toml")
    d = case.data
    assert d["potential"] == {
        "n": 2.0,
        "horizon": 5.0,
        "contact": True,
        "contact_exponent": 3.0,
        "softening": "linear",
        "many_body": False,
        "damage": True,
        "bonds": True,
    }
    assert d["material"]["thickness"] == 1.0 and "poisson" not in d["material"]
    assert d["material"]["plane"] == "stress"
    assert d["particles"]["arrangement"] == "square"
    assert d["loading"] == {
        "steps": 100,
        "max_cutbacks": 8,
        "mode": "fixed",
        "event_tolerance": 1e-3,
    }
    assert d["fracture"] == {
        "enabled": True,
        "strategy": "critical",
        "batch_tolerance": 0.01,
        "max_rounds": 2000,
    }
    assert d["solver"]["linear"] == "auto"
    assert d["solver"]["newton"]["tangent"] == "exact"
    assert d["output"] == {"directory": "out/small", "every": 1, "format": "vtu"}
    assert d["geometry"]["origin"] == [0.0, 0.0]
    assert d["units"] == {"length": "mm", "force": "N", "stress": "MPa"}
    assert isinstance(case, Case) and case.source == "cases/small.toml"
    assert case.text == SMALL


def test_integers_become_floats_and_source_names_output():
    case = parse_case(SMALL.replace("E = 2.0e4", "E = 20000"))
    assert case.material.E == 20000.0 and isinstance(case.data["material"]["E"], float)
    assert case.output.directory == "out/case"


def test_count_instead_of_spacing():
    case = parse_case(SMALL.replace("spacing = 2.0", "count = 11"))
    assert case.particles.spacing == pytest.approx(2.0)
    assert build_setup(case).model.particles.count == 11 * 16


def test_lower_upper_equals_width_height_with_origin():
    a = parse_case(
        SMALL.replace(
            "width = 20.0\nheight = 30.0", "origin = [5.0, -3.0]\nwidth = 20\nheight = 30"
        )
    )
    b = parse_case(
        SMALL.replace("width = 20.0\nheight = 30.0", "lower = [5, -3]\nupper = [25, 27]")
    )
    assert a.geometry == b.geometry
    pa, pb = build_setup(a).model.particles, build_setup(b).model.particles
    np.testing.assert_array_equal(pa.positions, pb.positions)


def test_linear_solver_spec_forms():
    case = parse_case(SMALL + '\n[solver]\nlinear = "splu"\n')
    assert build_setup(case).linear_solver == "splu"
    case = parse_case(
        SMALL + '\n[solver]\nlinear = { name = "amg", options = { tol = 1e-9, maxiter = 500 } }\n'
    )
    assert build_setup(case).linear_solver == ("amg", {"tol": 1e-9, "maxiter": 500})


def test_newton_and_fracture_options_reach_the_setup():
    text = SMALL + (
        "\n[solver.newton]\nrtol = 1e-9\nutol = 1e-7\nmax_iterations = 12\ntangent = 'clipped'\n"
        "\n[fracture]\nstrategy = 'all'\nbatch_tolerance = 0.05\nmax_rounds = 7\n"
        "\n[loading]\nsteps = 4\nmax_cutbacks = 3\n"
        "\n[output]\ndirectory = 'results/x'\nevery = 5\n"
    )
    case = parse_case(text)
    s = build_setup(case)
    assert s.newton is case.solver.newton and s.stepping is case.loading.stepping
    assert (s.newton.rtol, s.newton.utol, s.newton.max_iterations) == (1e-9, 1e-7, 12)
    assert s.newton.tangent == "clipped"
    assert (s.fracture.strategy, s.fracture.batch_tolerance, s.fracture.max_rounds) == (
        "all",
        0.05,
        7,
    )
    assert s.stepping.max_cutbacks == 3
    np.testing.assert_allclose(s.load_factors, [0.25, 0.5, 0.75, 1.0])
    assert s.output == OutputOptions("results/x", 5)


def test_explicit_load_factors_and_loaded_set():
    text = SMALL.replace(
        'name = "bottom"\nregion = "bottom"\nfixed = ["x", "y"]',
        'name = "bottom"\nregion = "bottom"\nfixed = ["x"]\ndisplacement = { y = -0.001 }',
    )
    s = build_setup(parse_case(text + "\n[loading]\nload_factors = [0.1, 0.5, 1]\n"))
    np.testing.assert_allclose(s.load_factors, [0.1, 0.5, 1.0])
    assert s.loaded_set == "top"  # the largest prescribed displacement
    s = build_setup(parse_case(text + "\n[loading]\nloaded_set = 'bottom'\n"))
    assert s.loaded_set == "bottom" and s.loaded_component == 1


def test_loaded_component_sets_the_calibration_axis():
    text = SMALL.replace(
        'fixed = ["x"]\ndisplacement = { y = 0.01 }', "displacement = { x = 0.01, y = 0.0 }"
    )
    s = build_setup(parse_case(text))
    assert s.loaded_component == 0 and s.calibration.youngs_modulus == pytest.approx(2e4)


# -- regions, holes, notches ---------------------------------------------------------
def _sets(text: str) -> dict:
    return {s.name: s for s in build_setup(parse_case(text)).model.constraints}


def test_edges_corners_and_boxes():
    text = SMALL + (
        "\n[[supports]]\nname = 'left'\nregion = 'left'\nfixed = ['x']\n"
        "\n[[supports]]\nname = 'corner'\nregion = 'top_right'\nfixed = ['x']\n"
        "\n[[supports]]\nname = 'box'\nregion = { xmin = 9.0, xmax = 11.0, ymin = 14, ymax = inf }"
        "\nfixed = ['x']\n"
    )
    text = text.replace('fixed = ["x"]\ndisplacement = { y = 0.01 }', "displacement = { y = 0.01 }")
    sets = _sets(text)
    n_x = 11
    assert sets["bottom"].indices.size == n_x and sets["top"].indices.size == n_x
    assert sets["left"].indices.size == 16
    (corner,) = sets["corner"].indices
    particles = build_setup(parse_case(text)).model.particles
    np.testing.assert_array_equal(particles.positions[corner], [20.0, 30.0])
    boxed = particles.positions[sets["box"].indices]
    assert np.all(boxed[:, 0] == 10.0) and np.all(boxed[:, 1] >= 14.0)
    assert sets["box"].indices.size == 9  # y = 14, 16, ..., 28, 30


def test_triangular_left_edge_takes_both_staggered_rows():
    text = SMALL.replace("spacing = 2.0", "spacing = 2.0\narrangement = 'triangular'")
    text += "\n[[supports]]\nname = 'left'\nregion = 'left'\nfixed = ['x']\n"
    setup = build_setup(parse_case(text))
    x = setup.model.particles.positions
    left = {s.name: s for s in setup.model.constraints}["left"].indices
    rows = np.unique(np.round(x[:, 1], 6))
    assert left.size == rows.size  # one particle per row, staggered rows included
    assert np.all(x[left, 0] <= 1.0 + 1e-9)


def test_holes_remove_particles_and_cut_bonds_through_them():
    text = SMALL.replace("spacing = 2.0", "spacing = 1.0")
    plain = build_setup(parse_case(text)).model
    holed = build_setup(
        parse_case(text + "\n[[geometry.holes]]\ncenter = [10.0, 15.0]\nradius = 3.0\n")
    ).model
    x = plain.particles.positions
    inside = np.sum((x - [10.0, 15.0]) ** 2, axis=1) < 9.0
    assert holed.particles.count == plain.particles.count - inside.sum()
    # no intact bond's segment passes within the radius of the centre
    p = holed.particles.positions[holed.pairs.i[holed.pairs.bonded]]
    q = holed.particles.positions[holed.pairs.j[holed.pairs.bonded]]
    t = np.linspace(0, 1, 21)[:, None, None]
    pts = p[None] + t * (q - p)[None]
    assert np.min(np.linalg.norm(pts - [10.0, 15.0], axis=2)) >= 3.0 - 1e-9


def test_bonds_through_a_small_hole_are_cut():
    """A hole of one particle: the bonds that bridged it become contact-only."""
    text = SMALL.replace("spacing = 2.0", "spacing = 1.0")
    model = build_setup(
        parse_case(text + "\n[[geometry.holes]]\ncenter = [10.0, 15.0]\nradius = 0.5\n")
    ).model
    x = model.particles.positions
    assert model.particles.count == 21 * 31 - 1
    cut = ~model.pairs.bonded
    assert np.count_nonzero(cut) > 0
    ends = np.sort(np.stack([x[model.pairs.i[cut], 0], x[model.pairs.j[cut], 0]]), axis=0)
    assert {(9.0, 11.0)} <= {tuple(e) for e in ends.T}


def test_notch_removes_particles_and_is_not_bridged():
    text = SMALL.replace("spacing = 2.0", "spacing = 1.0") + (
        "\n[[geometry.notches]]\nvertices = [[-1, 14.6], [8.5, 14.6], [8.5, 15.4], [-1, 15.4]]\n"
    )
    model = build_setup(parse_case(text)).model
    x = model.particles.positions
    assert not np.any((x[:, 0] <= 8) & (np.abs(x[:, 1] - 15.0) < 0.1))  # row y = 15 removed
    # no bond joins the two flanks of the notch
    i, j = model.pairs.i[model.pairs.bonded], model.pairs.j[model.pairs.bonded]
    below, above = x[i, 1] < 15, x[j, 1] > 15
    flank = (np.minimum(x[i, 0], x[j, 0]) < 7.5) & (np.maximum(x[i, 0], x[j, 0]) < 7.5)
    assert not np.any(below & above & flank)


# -- errors ----------------------------------------------------------------------
def test_case_error_is_one_line_with_key_value_and_source():
    with pytest.raises(CaseError) as info:
        parse_case(SMALL.replace("E = 2.0e4", "E = -5"), "my.toml")
    err = info.value
    assert str(err) == "my.toml: material.E = -5: must be > 0"
    assert err.key == "material.E" and err.value == -5 and err.source == "my.toml"
    assert isinstance(err, ValueError)


def test_multiline_reasons_are_folded_to_one_line():
    err = CaseError("first\nsecond", "a.b", 1)
    assert "\n" not in str(err) and str(err) == "a.b = 1: first second"


def test_load_case_missing_file_and_directory(tmp_path):
    with pytest.raises(CaseError, match="not found"):
        load_case(tmp_path / "nope.toml")
    with pytest.raises(CaseError, match="directory"):
        load_case(tmp_path)
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(CaseError, match="not UTF-8"):
        load_case(bad)


def test_syntax_error_names_the_line():
    with pytest.raises(CaseError, match=r"TOML syntax error: .*line 3"):
        parse_case("[material]\nE = 1\nfoo = = 2\n")


def test_parse_case_refuses_non_text():
    with pytest.raises(CaseError):
        parse_case(b"[material]")  # type: ignore[arg-type]


def test_case_is_frozen():
    case = parse_case(SMALL)
    with pytest.raises(AttributeError):
        case.text = ""  # type: ignore[misc]


# -- documentation -------------------------------------------------------------------
def test_every_schema_key_is_documented():
    doc = (ROOT / "docs" / "case-format.md").read_text()
    missing = [path for path, _ in iter_keys() if f"`{path}`" not in doc]
    assert not missing, f"undocumented keys: {missing}"


@pytest.mark.parametrize(
    ("dim", "listed", "absent"),
    [(2, "top_right", "front"), (3, "bottom_left_back", None)],
)
def test_an_unknown_region_lists_the_names_of_the_case_dimension(dim, listed, absent):
    """A 2D case's region error lists the 2D names only; a 3D case's lists the 3D ones too."""
    from _builders import SMALL_CASE, support

    text = SMALL_CASE.split("\n[[supports]]")[0]
    if dim == 3:
        box = "dim = 3\nlower = [0.0, 0.0, 0.0]\nupper = [8.0, 8.0, 8.0]"
        text = text.replace("width = 20.0\nheight = 30.0", box)
    text += "\n" + support("b", "xy" if dim == 2 else "xyz", region="bottm")
    text += "\n" + support("t", uy=0.1, region="top")
    with pytest.raises(CaseError) as exc:
        parse_case(text)
    message = str(exc.value)
    assert "supports[0].region = 'bottm'" in message and listed in message
    assert "\n" not in message
    if absent is not None:
        assert absent not in message
