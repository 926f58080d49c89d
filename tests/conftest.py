"""Shared fixtures. Robot models are loaded once per session; tests must not mutate them."""

from __future__ import annotations

import numpy as np
import pytest

import robots


@pytest.fixture(scope="session")
def arm():
    return robots.load("two_link_arm")


@pytest.fixture(scope="session")
def ubot():
    return robots.load("ubot")


@pytest.fixture(scope="session")
def panda():
    return robots.load("panda")


@pytest.fixture(scope="session")
def talos():
    return robots.load("talos")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
