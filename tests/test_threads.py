"""cbopt.threads: a block's BLAS thread count, set and restored; bad counts refused."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info

from cbopt.dmp import EnergySettings
from cbopt.errors import InputError
from cbopt.threads import blas_threads


def blas_counts() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_a_block_runs_on_the_count_asked_and_the_process_setting_comes_back():
    before = blas_counts()
    assert before, "NumPy's BLAS is not visible to threadpoolctl"
    with blas_threads(1):
        assert blas_counts() == [1] * len(before)
    assert blas_counts() == before
    with blas_threads(None):
        assert blas_counts() == before


@pytest.mark.parametrize("count", [0, -1, 1.5, True, "1"])
def test_a_bad_thread_count_is_refused(count):
    with pytest.raises(InputError, match="integer ≥ 1 or None"):
        blas_threads(count)
    with pytest.raises(InputError, match=r"EnergySettings\.blas_threads"):
        EnergySettings(blas_threads=count)
