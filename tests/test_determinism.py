"""The same case gives a bit-identical history on the same machine."""

from _runs import write_case

from pldem.cli import run as run_cli


def test_two_runs_are_bit_identical(tmp_path):
    case = write_case(tmp_path, steps=60, every=20)
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_cli.main([str(case), "-o", str(a), "-q"]) == 0
    assert run_cli.main([str(case), "-o", str(b), "-q"]) == 0
    for name in ("history.csv", "removals.csv"):
        assert (a / name).read_text() == (b / name).read_text()
