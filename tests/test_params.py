"""Parameter validation: every rule names the field, the value and the rule."""

import math

import pytest

from pdav import Gains, Initial, Integrator, ParameterError, Plant, Reference, Segment


@pytest.mark.parametrize(
    ("kwargs", "field", "rule"),
    [
        ({"inertia": [[1, 0], [0, 1]]}, "inertia", "3x3"),
        ({"inertia": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}, "inertia", "symmetric"),
        ({"inertia": [[1, 0, 0], [0, -1, 0], [0, 0, 1]]}, "inertia", "positive definite"),
        ({"inertia": [[1, 0, 0], [0, 1, 0], [0, 0, 3]]}, "inertia", "triangle"),
        ({"inertia": [[1, 0, 0], [0, math.nan, 0], [0, 0, 1]]}, "inertia", "finite"),
        ({"mass": -1.0}, "mass", "zero or positive"),
        ({"arm": math.inf}, "arm", "finite"),
        ({"propeller_torque": [0, 0]}, "propeller_torque", "3 real numbers"),
        ({"thrust": ["a", 0, 0]}, "thrust", "3 real numbers"),
    ],
)
def test_plant_rules(kwargs, field, rule):
    with pytest.raises(ParameterError) as e:
        Plant(**kwargs)
    assert e.value.field == field
    assert rule in str(e.value)


@pytest.mark.parametrize("name", ["Lambda", "eta", "gamma"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan])
def test_gains_positive_and_finite(name, value):
    with pytest.raises(ParameterError, match=name):
        Gains(**{name: value})


def test_segment_and_reference_rules():
    with pytest.raises(ParameterError, match="nonzero"):
        Segment(axis=(0, 0, 0))
    with pytest.raises(ParameterError, match="duration.*positive"):
        Segment(duration=0.0)
    with pytest.raises(ParameterError, match="'paper' or 'consistent'"):
        Reference(kind="literal")
    with pytest.raises(ParameterError, match="hold"):
        Reference(hold=-0.1)
    with pytest.raises(ParameterError, match="spin"):
        Reference(spin=math.nan)


def test_integrator_rules():
    with pytest.raises(ParameterError, match="step"):
        Integrator(step=-1e-6)
    with pytest.raises(ParameterError, match="whole number of steps"):
        Integrator(step=3e-6, sample_rate=10_000.0)
    with pytest.raises(ParameterError, match="must not exceed"):
        Integrator(step=1e-3, sample_rate=10_000.0)
    with pytest.raises(ParameterError, match="method"):
        Integrator(method="euler")
    assert Integrator(step=5e-6, sample_rate=10_000.0).steps_per_sample == 20


def test_defaults_are_the_papers():
    g = Gains()
    assert (g.Lambda, g.eta, g.gamma) == (25e6, 12e3, 500.0)  # eq:gains
    assert Plant().inertia[0][1] == 0.762e-5  # eq:Ji
    ref = Reference()
    assert ref.spin == 1000.0 and ref.duration == 4.5
    assert Initial().omega is None
    with pytest.raises(ParameterError, match="initial omega"):
        Initial(omega=(0, 0))
