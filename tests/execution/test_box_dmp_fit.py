"""The DMP of the uBot's Control Basis demonstration (the box task, both arms, re-timed as
the DMP learns it): the rollout fit reproduces it; the forcing-term fit, through the
recording's own velocities, does not as closely."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP
from cbopt.execution import retime
from cbopt.tasks import box


@pytest.fixture(scope="module")
def shown(box_demonstration):
    """The arms' motor command of the CB program (reach, squeeze, lift, place, release),
    its pauses cut and its slow tails played faster (:data:`cbopt.tasks.box.RETIME`)."""
    robot, _, demo = box_demonstration
    return retime(demo, robot, "arms", box.RETIME).trajectory


def errors(dmp: DMP, shown) -> np.ndarray:
    """The rollout at 1 kHz against the demonstration's samples (rad)."""
    roll = dmp.rollout(dt=1e-3)
    at = np.column_stack([np.interp(shown.t - shown.t[0], roll.t, x) for x in roll.x.T])
    return at - shown.q


def test_the_rollout_fit_reproduces_the_cb_demonstration(shown):
    """100 Gaussians per joint over the 9.8 s movement: RMSE ≤ 1e-3 rad and max ≤ 0.03 rad
    (measured 8.9e-4 and 0.018); the forcing-term fit of the same recording misses it by
    14× that RMSE (its velocities are the motor command's, not its positions'
    derivatives)."""
    assert shown.duration > 9.0 and shown.n_dof == 8
    dmp = DMP(shown.n_dof, n_basis=100).fit(shown)
    assert dmp.fit_info.method == "rollout" and dmp.fit_info.reproduces
    e = errors(dmp, shown)
    assert np.sqrt(np.mean(e**2)) <= 1e-3 and np.abs(e).max() <= 0.03
    assert dmp.fit_info.reproduction_rmse == pytest.approx(np.sqrt(np.mean(e**2)), rel=0.05)
    forcing = DMP(shown.n_dof, n_basis=100).fit(shown, method="lstsq", reproduction_tol=1.0)
    assert forcing.fit_info.reproduction_rmse > 5 * dmp.fit_info.reproduction_rmse
