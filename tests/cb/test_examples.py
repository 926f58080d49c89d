"""The examples in the package docstrings run and say what they show."""

from __future__ import annotations

import doctest

import pytest

import cbopt.cb
import cbopt.cb.hqp


@pytest.mark.parametrize("module", [cbopt.cb, cbopt.cb.hqp])
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
