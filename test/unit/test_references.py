"""Each reference's analytic rate against a central difference of its value."""

import pytest

from pam_joint_control.core.references import Chirp, Constant, Sine, SmoothStep, make_reference

REFERENCES = [
    Constant(2.0),
    Sine(6.8, 1.0, 1.5),
    SmoothStep(1.0, 3.0, 0.5, 0.4),
    Chirp(0.0, 2.0, 0.1, 5.0, 4.0),
]


@pytest.mark.parametrize("reference", REFERENCES, ids=lambda r: type(r).__name__)
@pytest.mark.parametrize("t", [0.0, 0.3, 0.61, 0.75, 2.0, 3.99, 4.5])
def test_rate_is_the_derivative(reference, t):
    h = 1e-6
    numeric = (reference.value(t + h) - reference.value(t - h)) / (2 * h)
    assert reference.rate(t) == pytest.approx(numeric, rel=1e-5, abs=1e-4)


def test_values_by_hand():
    assert Sine(6.8, 1.0, 1.5).value(1.0 / 6.0) == pytest.approx(7.8)  # quarter period
    assert SmoothStep(1.0, 3.0, 0.5, 0.4).value(0.7) == pytest.approx(2.0)  # midpoint
    assert SmoothStep(1.0, 3.0, 0.5, 0.4).value(10.0) == 3.0
    assert Chirp(0.0, 1.0, 1.0, 1.0, 2.0).value(0.25) == pytest.approx(1.0)


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown reference kind"):
        make_reference("square", 0.0, 1.0, 1.0)
