"""The shared builder helpers (flagenv/fidelity/_build.py): axis specs."""
import pytest

from flagenv.fidelity._build import format_axis, parse_axis


def test_axis_spec_round_trip():
    for axis in [(0.0, 0.125, 5), (0.01, 10.0, 7), (-0.3, 0.3, 9)]:
        assert parse_axis(format_axis(axis)) == axis


@pytest.mark.parametrize("spec", ["0:1", "a:b:c", "0:1:2.5", ""])
def test_bad_axis_spec_is_one_clear_error(spec):
    with pytest.raises(ValueError, match="start:stop:count"):
        parse_axis(spec)
