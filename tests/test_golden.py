"""The golden-value helpers: what a comparison on a machine of another arithmetic lets through."""

import pytest

from tests.golden import DIGESTS, arithmetic, assert_close


def test_arithmetic_names_the_machine():
    import platform

    assert arithmetic().startswith(platform.machine() + " ")


def test_close_numbers_pass_and_digests_are_left_out():
    want = {"cost": 0.6135627851916434, "flight": "5eb2d67c4654ff5b5a4577d0", "rows": [[["a", 1], 2.5, True]]}
    value = {"cost": 0.6135627851916434 * (1 + 2e-10), "flight": "925f9fea86d03df876652f3e",
             "rows": [[["a", 1], 2.5, True]]}
    assert "flight" in DIGESTS
    assert_close(value, want, rel=1e-6)


@pytest.mark.parametrize("change", [
    lambda v: v.update(cost=v["cost"] * (1 + 1e-4)),  # a number off by more than the tolerance
    lambda v: v["rows"][0][0].__setitem__(0, "b"),  # a key
    lambda v: v["rows"][0].__setitem__(2, False),  # a verdict
    lambda v: v["rows"].append([]),  # a record more
    lambda v: v.pop("cost"),  # a field less
])
def test_anything_else_that_differs_fails(change):
    want = {"cost": 0.6135627851916434, "flight": "5eb2d67c4654ff5b5a4577d0", "rows": [[["a", 1], 2.5, True]]}
    value = {"cost": 0.6135627851916434, "flight": "5eb2d67c4654ff5b5a4577d0", "rows": [[["a", 1], 2.5, True]]}
    change(value)
    with pytest.raises(AssertionError):
        assert_close(value, want, rel=1e-6)


def test_regenerating_keeps_the_file_s_indentation(tmp_path, monkeypatch):
    import tests.golden as g

    path = tmp_path / "g.json"
    path.write_text('{\n "a": 1.0,\n "b": [\n  2\n ]\n}\n')
    monkeypatch.setattr(g, "REGEN", True)
    assert g.golden(path, "a", 1.5) == 1.5
    assert path.read_text() == '{\n "a": 1.5,\n "b": [\n  2\n ]\n}\n'


def test_regenerating_on_another_arithmetic_is_refused(tmp_path, monkeypatch):
    import tests.golden as g

    path = tmp_path / "g.json"
    path.write_text('{\n  "arithmetic": "vax fp"\n}\n')
    assert not g.same_arithmetic(path)
    monkeypatch.setattr(g, "REGEN", True)
    with pytest.raises(pytest.fail.Exception, match="recorded on vax fp"):
        g.same_arithmetic(path)
    assert "vax fp" in path.read_text()
