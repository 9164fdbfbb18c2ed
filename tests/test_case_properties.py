"""Property test: a mutated case either builds or raises CaseError, never anything else."""

from __future__ import annotations

import copy
import sys
from typing import Any

import pytest
from _builders import support
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pldem.case import CaseError, build_setup, parse_case
from pldem.case_schema import printable
from pldem.overrides import toml_key, toml_value

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

# A small valid case touching every section: 11 x 16 particles with a crack, a hole,
# a notch, an edge and a box region.  max_count keeps mutated sizes cheap.
BASE_TEXT = (
    """
[case]
title = "property base"

[units]
length = "mm"

[material]
E = 2.0e4
tensile_strength = 5.0
thickness = 1.0
poisson = 0.2

[particles]
arrangement = "square"
spacing = 4.0
max_count = 5000

[geometry]
width = 40.0
height = 60.0

[[geometry.cracks]]
start = [-1.0, 27.3]
end = [14.0, 32.7]

[[geometry.holes]]
center = [30.0, 45.0]
radius = 3.0

[[geometry.notches]]
vertices = [[37.0, 6.0], [41.0, 6.0], [41.0, 10.0], [37.0, 10.0]]

[potential]
n = 2.0
horizon = 5.0
contact = true
contact_exponent = 3.0
"""
    + support("bottom", "xy")
    + "\n"
    + support("top", "x", 0.1, region="{ ymin = 59.0 }")
    + """
[loading]
steps = 5
max_cutbacks = 4

[fracture]
enabled = true
strategy = "critical"
batch_tolerance = 0.01
max_rounds = 100

[solver]
linear = { name = "splu", options = { permc_spec = "COLAMD" } }

[solver.newton]
rtol = 1e-8
tangent = "exact"

[output]
directory = "out/property"
every = 2
"""
)
BASE = tomllib.loads(BASE_TEXT)


def dumps(document: dict) -> str:
    """A TOML document: one ``key = inline value`` line per top-level key."""
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in document.items())


def test_serializer_round_trips_the_base_case():
    assert tomllib.loads(dumps(BASE)) == BASE
    build_setup(parse_case(dumps(BASE)))


def paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys/indices) to a value inside ``node``."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out += paths(v, prefix + (i,))
    return out


def containers(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Paths to every table (where a key can be added)."""
    out = [prefix] if isinstance(node, dict) else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += containers(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += containers(v, prefix + (i,))
    return out


ALL_PATHS = paths(BASE)
ALL_TABLES = containers(BASE)

numbers = st.one_of(
    st.sampled_from([0, -1, 1, 2, 3, 0.0, -0.0, 1e-300, 1e300, 0.5, 1.5, 1e6, -1e6, 2.0e4]),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
)
scalars = st.one_of(
    numbers,
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["square", "bottom", "top", "x", "y", "auto", "splu", "critical", ""]),
)
values = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(st.text(min_size=1, max_size=6), children, max_size=3),
    ),
    max_leaves=6,
)


def get(node: Any, path: tuple) -> Any:
    for p in path:
        node = node[p]
    return node


@st.composite
def mutated(draw) -> dict:
    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delete", "replace", "replace", "add"]))
        live = paths(doc)
        if kind in ("delete", "replace") and live:
            path = draw(st.sampled_from(live))
            parent = get(doc, path[:-1])
            if kind == "delete":
                del parent[path[-1]]
            else:
                parent[path[-1]] = draw(values)
        else:
            tables = containers(doc)
            table = get(doc, draw(st.sampled_from(tables)))
            name = draw(
                st.one_of(
                    st.text(min_size=1, max_size=10),
                    st.sampled_from(
                        [
                            "spacing",
                            "count",
                            "lower",
                            "upper",
                            "origin",
                            "steps",
                            "load_factors",
                            "loaded_set",
                            "options",
                            "xmin",
                            "fixed",
                            "displacement",
                            "E",
                        ]
                    ),
                )
            )
            table[name] = draw(values)
    return doc


@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(mutated())
def test_mutated_case_builds_or_raises_case_error(doc):
    text = dumps(doc)
    try:
        setup = build_setup(parse_case(text, "mutated.toml"))
    except CaseError as err:
        message = str(err)
        assert "\n" not in message and message.startswith("mutated.toml: ")
        if err.key is not None:
            assert printable(err.key) in message
        return
    assert setup.model.particles.count > 0
    assert setup.load_factors.size > 0


@pytest.mark.parametrize(
    "path",
    [p for p in ALL_PATHS if not isinstance(p[-1], int)],
    ids=lambda p: ".".join(map(str, p)),
)
def test_deleting_any_single_key_builds_or_raises_case_error(path):
    doc = copy.deepcopy(BASE)
    del get(doc, path[:-1])[path[-1]]
    try:
        build_setup(parse_case(dumps(doc)))
    except CaseError as err:
        assert "\n" not in str(err)


def test_a_feature_far_beyond_the_body_is_refused_in_one_line():
    """A notch vertex at -6.4e16 mm (found by the property test above) once asked the
    boundary sampling for 1e16 points (a MemoryError); it is a typo, refused by name."""
    text = BASE_TEXT.replace("[[37.0, 6.0], [41.0, 6.0]", "[[-6.4e16, 6.0], [41.0, 6.0]")
    with pytest.raises(CaseError) as exc:
        parse_case(text, "far.toml")
    message = str(exc.value)
    assert "geometry.notches[0].vertices" in message and "6.4e+16" in message
    assert "\n" not in message
