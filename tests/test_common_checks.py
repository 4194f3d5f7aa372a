"""dom_tasks.common.checks: the one option-check helper of every layer."""

import math

import numpy as np
import pytest

from dom_tasks.common.checks import is_finite, is_integer, is_positive, is_real, require, require_integer


def test_booleans_are_not_numbers_and_numpy_scalars_are():
    for value in (True, False, "1", None, [1]):
        assert not (is_integer(value) or is_real(value) or is_finite(value) or is_positive(value))
    for value in (3, np.int64(3), np.uint8(3)):
        assert is_integer(value) and is_real(value) and is_positive(value)
    for value in (2.5, np.float32(2.5), np.float64(2.5)):
        assert not is_integer(value) and is_real(value) and is_finite(value) and is_positive(value)
    for value in (math.inf, -math.inf, math.nan, np.float64("nan")):
        assert is_real(value) and not (is_finite(value) or is_positive(value))
    assert is_finite(0.0) and not is_positive(0.0) and not is_positive(-1)


def test_require_names_the_option_the_value_and_what_is_allowed():
    require("steps", 3, True, "an integer >= 1")
    with pytest.raises(ValueError, match=r"^steps must be an integer >= 1, got 0$"):
        require("steps", 0, False, "an integer >= 1")
    with pytest.raises(ValueError, match=r"^oracle: noise_mm must be >= 0, got 'x'$"):
        require("noise_mm", "x", False, ">= 0", owner="oracle")


def test_require_integer_takes_integers_from_its_minimum():
    for value in (2, np.int64(5)):
        require_integer("seeds", value, 2)
    for value in (1, 2.0, True, "2", None):
        with pytest.raises(ValueError, match=rf"^study: seeds must be an integer >= 2, got {value!r}$"):
            require_integer("seeds", value, 2, owner="study")
