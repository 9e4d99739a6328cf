import math

import numpy as np
import pytest

from h4_control.errors import H4ControlError, ParameterError
from h4_control.validation import (
    ParameterSpec,
    choice,
    finite_float,
    integer,
    positive_float,
    vector4,
)


@pytest.mark.parametrize(
    ('value', 'kwargs', 'reason'),
    [
        ('fast', {}, 'must be a number'),
        (True, {}, 'must be a number'),
        (math.nan, {}, 'must be finite'),
        (-math.inf, {}, 'must be finite'),
        (0.0, {'low': 0.0, 'strict': True}, 'must be > 0'),
        (-0.5, {'low': 0.0}, 'must be >= 0'),
        (3.0, {'high': 2.0}, 'must be <= 2'),
        (5.0, {'low': 1.0, 'high': 2.0}, 'is above the maximum 2'),
        (0.5, {'low': 1.0, 'high': 2.0}, 'is below the minimum 1'),
    ],
)
def test_a_refusal_carries_key_value_and_reason(value, kwargs, reason):
    with pytest.raises(ParameterError) as info:
        finite_float('drive.rate', value, 'Hz', **kwargs)
    err = info.value
    assert isinstance(err, H4ControlError)
    assert isinstance(err, ValueError)
    assert (err.key, err.reason) == ('drive.rate', reason)
    assert err.value is value
    assert str(err) == f'drive.rate: {reason} (Hz), got {value!r}'


def test_accepted_values_come_back_converted():
    assert finite_float('k', 3) == 3.0
    assert isinstance(finite_float('k', 3), float)
    assert positive_float('k', 1e-9, 's') == 1e-9
    assert integer('k', 654000.0, 'counts/rev', low=1) == 654000
    assert choice('mode', 'paper', ('paper', 'feedforward')) == 'paper'
    assert vector4('pose', np.array([0.0, 0.1, -0.3, 0.2]), 'm, m, m, rad') == (0.0, 0.1, -0.3, 0.2)


def test_integers_and_choices_are_refused_with_a_reason():
    with pytest.raises(ParameterError, match=r'k: must be an integer, got 2\.5'):
        integer('k', 2.5)
    with pytest.raises(ParameterError, match=r'k: must be an integer, got 2\.0'):
        integer('k', 2.0, exact=True)
    with pytest.raises(ParameterError, match=r'bits: must be an integer in \[2, 32\] \(bits\)'):
        integer('bits', 33, 'bits', low=2, high=32)
    with pytest.raises(ParameterError, match="mode: is not one of paper, feedforward, got 'pid'"):
        choice('mode', 'pid', ('paper', 'feedforward'))


def test_a_vector_names_the_bad_item():
    with pytest.raises(ParameterError, match=r'pose: must have 4 values \(m\), got \[0\.0, 1\.0\]'):
        vector4('pose', [0.0, 1.0], 'm')
    with pytest.raises(ParameterError, match=r'pose\[2\]: must be finite \(m\), got nan'):
        vector4('pose', (0.0, 0.0, math.nan, 0.0), 'm')
    with pytest.raises(ParameterError, match='pose: must have 4 values'):
        vector4('pose', 'abcd', 'm')


SPEC = ParameterSpec('rate', 1000.0, 'loop rate (Hz)', 100.0, 2000.0, unit='Hz')
VECTOR = ParameterSpec('pose', (0.0, 0.0, -0.3, 0.0), 'pose (m, rad)', -1.0, 1.0)
WORD = ParameterSpec('clock', 'realtime', 'clock source', choices=('realtime', 'lockstep'))


@pytest.mark.parametrize(
    ('spec', 'value', 'text'),
    [
        (SPEC, 5, 'rate: is below the minimum 100 (Hz), got 5.0'),
        (SPEC, 'fast', "rate: expected float (Hz), got 'fast'"),
        (SPEC, True, 'rate: expected float (Hz), got True'),
        (SPEC, math.inf, 'rate: must be finite (Hz), got inf'),
        (VECTOR, [0.0, 0.0], 'pose: expected 4 values, got [0.0, 0.0]'),
        (VECTOR, [0.0, 0.0, -3.0, 0.0], 'pose[2]: is below the minimum -1, got -3.0'),
        (WORD, 'wall', "clock: is not one of realtime, lockstep, got 'wall'"),
    ],
)
def test_a_spec_explains_a_refusal_and_require_raises_it(spec, value, text):
    assert spec.check(value) == text
    with pytest.raises(ParameterError) as info:
        spec.require(value)
    assert str(info.value) == text


def test_a_spec_accepts_its_default_and_an_int_for_a_float():
    for spec in (SPEC, VECTOR, WORD):
        assert spec.check(spec.default) is None
    assert SPEC.check(1500) is None
    assert SPEC.type is float
    assert VECTOR.type is tuple
