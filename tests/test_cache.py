"""The persistent cache of slow, pure results (pldem.cache): a value read back is the one
computed, bit for bit; a different key or a broken file is computed again."""

import numpy as np

from pldem import cache


def _counted(calls):
    @cache.persistent(("cache.py",))
    def slow_square(x: float) -> float:
        calls.append(x)
        return x * x / 3.0

    return slow_square


def test_a_value_is_computed_once_and_read_back_exactly(tmp_path, monkeypatch):
    monkeypatch.setenv("PLDEM_CACHE_DIR", str(tmp_path))
    calls: list = []
    f = _counted(calls)
    first = f(0.1)
    again = _counted(calls)(0.1)  # a new process would see only the file
    assert calls == [0.1] and again == first  # == on floats: bit for bit
    assert len(list(tmp_path.glob("slow_square-*.json"))) == 1
    f(0.2)
    assert calls == [0.1, 0.2]


def test_off_and_broken_files_compute(tmp_path, monkeypatch):
    monkeypatch.setenv("PLDEM_CACHE_DIR", "off")
    calls: list = []
    f = _counted(calls)
    f(1.0), f(1.0)
    assert calls == [1.0, 1.0]
    monkeypatch.setenv("PLDEM_CACHE_DIR", str(tmp_path))
    f(1.0)
    (path,) = tmp_path.glob("slow_square-*.json")
    path.write_text("{not json")
    assert f(1.0) == 1.0 / 3.0 and calls == [1.0, 1.0, 1.0, 1.0]


def test_homogenised_constants_come_back_bit_identical(tmp_path, monkeypatch):
    from pldem import homogenisation as h

    monkeypatch.setenv("PLDEM_CACHE_DIR", str(tmp_path))
    args = ("perturbed_square", 0.3, 5.0, 2.0, 0, 2, (0,), 12)
    h._mean_constants.cache_clear()
    computed = h._mean_constants(*args)
    assert len(list(tmp_path.glob("_mean_constants-*.json"))) == 1
    h._mean_constants.cache_clear()  # as in a new process: only the file is left
    read = h._mean_constants(*args)
    assert read is not computed
    for a, b in zip(computed, read):
        assert np.array_equal(a.voigt, b.voigt)
        assert (a.youngs_modulus, a.strength_ratio, a.fracture_ratio) == (
            b.youngs_modulus,
            b.strength_ratio,
            b.fracture_ratio,
        )
