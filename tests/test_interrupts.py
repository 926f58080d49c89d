"""Ctrl-C through CasADi: without cbopt.interrupts CasADi turns a KeyboardInterrupt raised
in a Python callback into its own RuntimeError, and IPOPT goes on after one raised in its
interrupt check; inside kept_interrupts() both come out as the KeyboardInterrupt, IPOPT is
stopped at its next iteration, and an energy optimisation interrupted anywhere raises it
instead of returning a (failed or finished) result."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator

import casadi as ca
import numpy as np
import pytest

from cbopt import interrupts
from cbopt.dmp.optimize import EnergySettings, optimize_energy
from cbopt.interrupts import kept_interrupts
from tests.dmp.energy_cases import DT, ubot_arm


@pytest.fixture(autouse=True)
def sigint_raises() -> Iterator[None]:
    """Python's own SIGINT handler, whatever this process inherited (a test run started
    in the background of a shell ignores SIGINT)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


class SelfInterrupting(ca.Callback):
    """``f(x) = 2x``, sending its own process SIGINT while it evaluates (as a Ctrl-C that
    lands in Pinocchio's dynamics inside an NLP)."""

    def __init__(self) -> None:
        ca.Callback.__init__(self)
        self.construct("self_interrupting", {})

    def eval(self, arg):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs between these bytecodes
            pass
        return [2 * arg[0]]


def test_casadi_turns_a_ctrl_c_in_a_callback_into_its_own_error():
    f = SelfInterrupting()
    with pytest.raises(RuntimeError):  # the premise: the KeyboardInterrupt is gone
        f(1.0)


def test_kept_interrupts_raises_it_again_and_restores_the_handler():
    f = SelfInterrupting()
    with pytest.raises(KeyboardInterrupt) as info, kept_interrupts():
        f(1.0)
    assert isinstance(info.value.__context__, RuntimeError)  # CasADi's, chained
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not interrupts.pending()
    with kept_interrupts():  # and a block with no signal is left alone
        assert float(ca.Function("g", [x := ca.SX.sym("x")], [2 * x])(1.5)) == 3.0


def test_an_exception_a_handler_raises_comes_back_as_itself():
    class Stop(Exception):
        pass

    def handler(signum, frame):
        raise Stop(signum)

    signal.signal(signal.SIGINT, handler)
    with pytest.raises(Stop) as info, kept_interrupts():
        SelfInterrupting()(1.0)
    assert info.value.args == (signal.SIGINT,)
    with pytest.raises(Stop), kept_interrupts():  # raised in Python: passes straight through
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    assert signal.getsignal(signal.SIGINT) is handler


def _send_sigint_after(seconds: float) -> threading.Timer:
    timer = threading.Timer(seconds, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    return timer


def test_ipopt_stops_at_the_next_iteration():
    n = 200
    x = ca.MX.sym("x", n)
    nlp = {"x": x, "f": ca.sumsqr(ca.sin(3 * x) - 0.3) + ca.sumsqr(ca.diff(x)), "g": ca.sum1(x)}
    iterations = []

    class Count(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("count", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            shapes = {"f": (1, 1), "g": (1, 1), "lam_g": (1, 1), "lam_p": (0, 1)}
            return ca.Sparsity.dense(*shapes.get(name, (n, 1)))

        def eval(self, arg):
            iterations.append(interrupts.pending())
            if len(iterations) == 3:
                os.kill(os.getpid(), signal.SIGINT)  # between two iterations of IPOPT
            time.sleep(0.01)
            return [ca.DM(1 if interrupts.pending() else 0)]

    options = {"ipopt.print_level": 0, "print_time": 0, "ipopt.max_iter": 500,
               "ipopt.tol": 1e-14, "iteration_callback": Count()}  # fmt: skip
    solver = ca.nlpsol("s", "ipopt", nlp, options)
    with pytest.raises(KeyboardInterrupt), kept_interrupts():
        solver(x0=np.linspace(0, 1, n), lbg=1, ubg=1)
    assert len(iterations) <= 4  # stopped by the iteration after the signal


@pytest.mark.parametrize("delay", [0.1, 0.3, 0.6, 1.2], ids=lambda d: f"after {d} s")
def test_an_interrupted_energy_optimisation_raises_keyboard_interrupt(delay):
    # IPOPT takes 3-13 s on this case: the signal lands in the problem's build, CasADi's
    # (its Hessian through the Pinocchio callback) or IPOPT's iterations
    case = ubot_arm()
    settings = EnergySettings(progress=False, solver="ipopt")
    timer = _send_sigint_after(delay)
    try:
        with pytest.raises(KeyboardInterrupt):
            optimize_energy(case.dmp, case.robot, case.subgoals, joints=case.joints, dt=DT,
                            settings=settings)  # fmt: skip
    finally:
        timer.cancel()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
