"""cbopt.dmp against movement_primitives and pydmps on identical work.

A smooth demonstration (1 s, 1000 samples, starting and ending at rest) with 1 and 7 DOF,
50 Gaussians per DOF, 1000-step rollouts at the demonstration's rate. Measured for every
library: fit time, open-loop rollout time, online step time (over whole movements),
reproduction RMSE, the final error after a goal change of +0.1 rad (run to 3τ), and the
RMSE against the demonstration stretched to τ = 2. Aims on 7 DOF: fit ≤ 1 ms, rollout
≤ 1 ms, step ≤ 10 µs, RMSE ≤ 1e-4. Then cbopt's limit-checked rollouts beside its plain
one (reported, uniformly slowed, slowed where a bound binds).

Peers run in their documented DMP form closest to ours: movement_primitives'
``DMP(smooth_scaling=True)`` is Pastor et al.'s (2009) goal term, integrated with its
default step function (RK4, Cython when built); pydmps 0.2's ``DMPs_discrete`` is Schaal's
form with the ``(g − y0)`` scaling.

Then three sections added with issue 15, each timed by interleaved rounds (every round
times each contender once, medians reported) with BLAS pinned to one thread for all:

- the Cartesian DMP (a 1 s pose path turning 170°, 1001 samples, 50 Gaussians) beside
  movement_primitives' ``CartesianDMP(smooth_scaling=True)`` (Ude et al.'s quaternion
  DMP): fit, rollout, online step, and the reproduction's position and orientation
  errors (aim: rollout ≥ 10× faster, errors no larger);
- the time of the rollout fit (the default) beside the forcing-term fit's;
- the reproduction RMSE of each fit method on the uBot box task's Control Basis
  demonstration (8 joints, 9.8 s, re-timed as the DMP learns it, run in the simulator
  first) beside movement_primitives' DMP.

Run: ``python benchmarks/dmp_vs_peers.py``.
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # before numpy loads: one BLAS thread for all

import math  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402
from _timing import best_time, interleaved  # noqa: E402  # benchmarks/ is on sys.path

from cbopt.dmp import DMP, CartesianDMP, MotionLimits  # noqa: E402
from cbopt.dmp import quaternion as quat  # noqa: E402

N_SAMPLES, N_BASIS, DURATION = 1000, 50, 1.0
GOAL_SHIFT, TAU_SCALE = 0.1, 2.0


def demonstration(n_dof: int, t: np.ndarray, duration: float = DURATION) -> np.ndarray:
    """A minimum-jerk reach with a smooth detour per joint, at rest at both ends."""
    r = t / duration
    rng = np.random.default_rng(n_dof)
    x0, goal = rng.uniform(-1, 1, n_dof), rng.uniform(-1, 1, n_dof)
    amp, k = rng.uniform(-0.3, 0.3, n_dof), rng.uniform(1, 3, n_dof)
    reach = np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, goal - x0)
    bump = (16 * r**2 * (1 - r) ** 2)[:, None] ** 3
    return x0 + reach + amp * bump * np.sin(np.pi * np.outer(r, k))


def per_step(reset: Callable[[], object], step: Callable[[], object], repeat: int = 9) -> float:
    """Seconds per online step, timed over whole movements (reset, then one step per
    demonstration sample) so that every library is measured over the same phases."""

    def movement() -> None:
        reset()
        for _ in range(N_SAMPLES - 1):
            step()

    return best_time(movement, number=1, repeat=repeat) / (N_SAMPLES - 1)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    return float(np.sqrt(np.mean((a[:n] - b[:n]) ** 2)))


@dataclass
class Result:
    """One library's numbers on one case (seconds and radians); None where not measured."""

    fit: float
    rollout: float
    step: float
    rmse: float
    goal_error: float
    tau_rmse: float


class Case:
    """The demonstration, its stretched version and the shifted goal for ``n_dof``."""

    def __init__(self, n_dof: int) -> None:
        self.n_dof = n_dof
        self.t = np.linspace(0.0, DURATION, N_SAMPLES)
        self.dt = float(self.t[1])
        self.x = demonstration(n_dof, self.t)
        self.goal = self.x[-1] + GOAL_SHIFT

    def stretched(self, t: np.ndarray) -> np.ndarray:
        """The demonstration played at ``TAU_SCALE`` times its duration, at times ``t``."""
        return demonstration(self.n_dof, t / TAU_SCALE)


def run_cbopt(case: Case) -> Result:
    t, x = case.t, case.x
    dmp = DMP(case.n_dof, N_BASIS).fit(t, x)
    runs = [dmp.start()]  # the online run being timed
    goal_roll = dmp.rollout(goal=case.goal, duration=3 * dmp.tau)
    slow = dmp.rollout(tau=TAU_SCALE * dmp.tau)
    return Result(
        fit=best_time(lambda: DMP(case.n_dof, N_BASIS).fit(t, x), number=20),
        rollout=best_time(dmp.rollout, number=20),
        step=per_step(lambda: runs.__setitem__(0, dmp.start()), lambda: runs[0].step(case.dt)),
        rmse=rmse(dmp.rollout().x, x),
        goal_error=float(np.abs(goal_roll.x[-1] - case.goal).max()),
        tau_rmse=rmse(slow.x, case.stretched(slow.t)),
    )


def run_movement_primitives(case: Case) -> Result:
    from movement_primitives.dmp import DMP as MPDMP

    t, x = case.t, case.x

    def make():
        dmp = MPDMP(
            n_dims=case.n_dof,
            execution_time=DURATION,
            dt=case.dt,
            n_weights_per_dim=N_BASIS,
            smooth_scaling=True,
        )
        dmp.imitate(t, x)
        return dmp

    dmp = make()
    fit = best_time(make, number=5)
    rollout = best_time(dmp.open_loop, number=5, repeat=5)
    _, y = dmp.open_loop()
    start, zero = x[0].copy(), np.zeros(case.n_dof)
    step = per_step(dmp.reset, lambda: dmp.step(start, zero), repeat=3)
    dmp.configure(goal_y=case.goal)
    _, y_goal = dmp.open_loop(run_t=3 * DURATION)
    dmp.configure(goal_y=x[-1])
    dmp.execution_time_ = TAU_SCALE * DURATION
    t_slow, y_slow = dmp.open_loop()
    return Result(
        fit=fit,
        rollout=rollout,
        step=step,
        rmse=rmse(y, x),
        goal_error=float(np.abs(y_goal[-1] - case.goal).max()),
        tau_rmse=rmse(y_slow, case.stretched(t_slow)),
    )


def run_pydmps(case: Case) -> Result:
    from pydmps.dmp_discrete import DMPs_discrete

    x = case.x

    def make():
        dmp = DMPs_discrete(n_dmps=case.n_dof, n_bfs=N_BASIS, dt=case.dt)
        dmp.imitate_path(y_des=x.T.copy())
        return dmp

    dmp = make()
    fit = best_time(make, number=3, repeat=5)
    rollout = best_time(dmp.rollout, number=3, repeat=5)
    y, _, _ = dmp.rollout()  # y[k] is the state after step k + 1, i.e. at t = (k + 1) dt
    step = per_step(dmp.reset_state, dmp.step, repeat=3)
    y_ref = demonstration(case.n_dof, case.dt * np.arange(1, len(y) + 1))
    dmp.goal = case.goal.copy()
    y_goal, _, _ = dmp.rollout(timesteps=3 * dmp.timesteps)
    dmp.goal = x[-1].copy()
    slow_steps = int(TAU_SCALE * dmp.timesteps)
    y_slow, _, _ = dmp.rollout(timesteps=slow_steps, tau=1.0 / TAU_SCALE)  # τ < 1: slower
    return Result(
        fit=fit,
        rollout=rollout,
        step=step,
        rmse=rmse(y, y_ref),
        goal_error=float(np.abs(y_goal[-1] - case.goal).max()),
        tau_rmse=rmse(y_slow, case.stretched(case.dt * np.arange(1, slow_steps + 1))),
    )


PEERS: dict[str, Callable[[Case], Result]] = {
    "movement_primitives": run_movement_primitives,
    "pydmps": run_pydmps,
}

ROWS = (  # (label, attribute, unit scale, unit); lower is better in every row
    ("fit", "fit", 1e3, "ms"),
    ("rollout (1000 steps)", "rollout", 1e3, "ms"),
    ("online step", "step", 1e6, "µs"),
    ("reproduction RMSE", "rmse", 1.0, "rad"),
    ("goal +0.1 final error", "goal_error", 1.0, "rad"),
    ("τ = 2 RMSE", "tau_rmse", 1.0, "rad"),
)


def fmt(value: float, scale: float, unit: str) -> str:
    if unit in ("rad", "m"):
        return f"{value:9.2e}"
    return f"{value * scale:7.2f}{unit}"


def table(n_dof: int, ours: Result, peers: dict[str, Result | str]) -> None:
    print(f"\n== {n_dof}-DOF: {N_SAMPLES} samples over {DURATION:g} s, {N_BASIS} basis, "
          f"1000-step rollout")  # fmt: skip
    header = f"{'':24}{'cbopt':>11}"
    for name in peers:
        header += f"  {name:>20} {'peer/cbopt':>10}"
    print(header)
    for label, attr, scale, unit in ROWS:
        mine = getattr(ours, attr)
        line = f"{label:24}{fmt(mine, scale, unit):>11}"
        for res in peers.values():
            if isinstance(res, str):
                line += f"  {'—':>20} {'':>10}"
                continue
            theirs = getattr(res, attr)
            ratio = theirs / mine if mine else math.inf
            line += f"  {fmt(theirs, scale, unit):>20} {ratio:9.3g}×"
        print(line)
    for name, res in peers.items():
        if isinstance(res, str):
            print(f"  {name} could not run: {res}")


def limit_checked(case: Case) -> None:
    """The rollout with limits beside the plain one (no peer offers it): a speed limit of
    60 % of the movement's peak, checked (violations reported), slowed uniformly, and
    slowed only where it binds; times, time scales and the peak speed over the limit."""
    dmp = DMP(case.n_dof, N_BASIS).fit(case.t, case.x)
    plain = dmp.rollout()
    peak = np.abs(plain.v).max(axis=0)
    limits = MotionLimits(np.full(case.n_dof, -10.0), np.full(case.n_dof, 10.0), 0.6 * peak,
                          np.full(case.n_dof, np.inf))  # fmt: skip
    base = best_time(dmp.rollout, number=20)
    print(f"\n== {case.n_dof}-DOF rollout with limits (speed limit 60 % of the peak)")
    print(f"{'':34}{'time':>10}  {'/plain':>7}  {'time scale':>10}  {'peak/limit':>10}")
    print(f"{'plain rollout':34}{base * 1e3:8.3f}ms  {1.0:6.2f}×")
    for label, scaling in (
        ("checked (violations reported)", "none"),
        ("slowed uniformly", "uniform"),
        ("slowed where it binds", "local"),
    ):
        traj = dmp.rollout(limits=limits, time_scaling=scaling)
        seconds = best_time(lambda s=scaling: dmp.rollout(limits=limits, time_scaling=s),
                            number=20)  # fmt: skip
        over = float((np.abs(traj.v) / limits.velocity).max())
        print(f"{label:34}{seconds * 1e3:8.3f}ms  {seconds / base:6.2f}×  "
              f"{traj.time_scale:10.3f}  {over:10.3f}")  # fmt: skip


def main() -> None:
    print("peer/cbopt > 1: cbopt is that many times faster (times) or more accurate (errors)")
    aims = None
    for n_dof in (1, 7):
        case = Case(n_dof)
        ours = run_cbopt(case)
        peers: dict[str, Result | str] = {}
        for name, run in PEERS.items():
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    peers[name] = run(case)
            except Exception as exc:  # a peer that cannot run is reported, not fatal
                peers[name] = f"{type(exc).__name__}: {exc}"
        table(n_dof, ours, peers)
        aims = ours
    print("\naims on 7 DOF:")
    for label, value, limit, unit, scale in (
        ("fit ≤ 1 ms", aims.fit, 1e-3, "ms", 1e3),
        ("rollout ≤ 1 ms", aims.rollout, 1e-3, "ms", 1e3),
        ("online step ≤ 10 µs", aims.step, 10e-6, "µs", 1e6),
        ("RMSE ≤ 1e-4 rad", aims.rmse, 1e-4, "rad", 1.0),
    ):
        shown = f"{value:.2e} rad" if unit == "rad" else f"{value * scale:.3g} {unit}"
        print(f"  {label:22} {'met' if value <= limit else 'MISSED':7} ({shown})")
    limit_checked(Case(7))
    cartesian()
    fit_times()
    ubot_reproduction()


def pose_demonstration(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A 1 s reach that turns the frame 170° about a tilted axis (with a detour about z)
    while its origin moves along an arc, at rest at both ends: positions and quaternions."""
    r = t / t[-1]
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5
    bump = np.sin(np.pi * r) ** 2
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    turn = np.deg2rad(170.0) * np.outer(mj, axis) + 0.4 * np.outer(bump, [0.0, 0.0, 1.0])
    q = quat.multiply(quat.exp(turn), quat.exp(np.array([0.3, -0.2, 0.1])))
    return np.stack([0.4 * mj, 0.1 * bump, 0.3 + 0.2 * mj], axis=1), q


def cartesian() -> None:
    """The Cartesian DMP beside movement_primitives' CartesianDMP (module docstring)."""
    from movement_primitives.dmp import CartesianDMP as MPCartesianDMP

    t = np.linspace(0.0, DURATION, 1001)
    dt = float(t[1])
    p, q = pose_demonstration(t)
    y = np.hstack([p, q])

    def ours_fit() -> CartesianDMP:
        return CartesianDMP(N_BASIS).fit(t, p, q)

    def theirs_fit() -> MPCartesianDMP:
        dmp = MPCartesianDMP(execution_time=DURATION, dt=dt, n_weights_per_dim=N_BASIS,
                             int_dt=dt, smooth_scaling=True)  # fmt: skip
        dmp.imitate(t, y)
        dmp.configure(start_y=y[0], goal_y=y[-1])
        return dmp

    ours, theirs = ours_fit(), theirs_fit()
    runs = [ours.start()]

    def ours_movement() -> None:
        runs[0] = ours.start()
        for _ in range(t.size - 1):
            runs[0].step(dt)

    def theirs_movement() -> None:
        theirs.reset()
        state, rate = y[0].copy(), np.zeros(6)
        for _ in range(t.size - 1):
            state, rate = theirs.step(state, rate)

    times = interleaved({"ours fit": ours_fit, "theirs fit": theirs_fit,
                         "ours rollout": ours.rollout, "theirs rollout": theirs.open_loop},
                        number=5, repeat=11)  # fmt: skip
    steps = interleaved({"ours step": ours_movement, "theirs step": theirs_movement},
                        number=1, repeat=7)  # fmt: skip
    mine = ours.rollout()
    _, their_y = theirs.open_loop()
    n = min(len(their_y), t.size)
    rows = [
        ("fit", times["ours fit"], times["theirs fit"], 1e3, "ms"),
        ("rollout (1000 steps)", times["ours rollout"], times["theirs rollout"], 1e3, "ms"),
        ("online step", steps["ours step"] / (t.size - 1), steps["theirs step"] / (t.size - 1),
         1e6, "µs"),
        ("position RMSE", rmse(mine.position, p), rmse(their_y[:n, :3], p[:n]), 1.0, "m"),
        ("orientation RMSE", float(np.sqrt(np.mean(quat.angle(mine.orientation, q) ** 2))),
         float(np.sqrt(np.mean(quat.angle(their_y[:n, 3:], q[:n]) ** 2))), 1.0, "rad"),
        ("orientation max", float(quat.angle(mine.orientation, q).max()),
         float(quat.angle(their_y[:n, 3:], q[:n]).max()), 1.0, "rad"),
    ]  # fmt: skip
    print(f"\n== Cartesian DMP: 1 s pose path turning 170°, {t.size} samples, {N_BASIS} basis "
          "(medians of interleaved rounds)")  # fmt: skip
    print(f"{'':24}{'cbopt':>11}  {'movement_primitives':>20} {'peer/cbopt':>10}")
    for label, mine_value, theirs_value, scale, unit in rows:
        ratio = theirs_value / mine_value if mine_value else math.inf
        print(f"{label:24}{fmt(mine_value, scale, unit):>11}  "
              f"{fmt(theirs_value, scale, unit):>20} {ratio:9.3g}×")  # fmt: skip


def fit_times() -> None:
    """The rollout fit's time beside the forcing-term fit's (7 DOF, 1000 samples)."""
    case = Case(7)
    times = interleaved({method: (lambda m=method: DMP(7, N_BASIS).fit(case.t, case.x, method=m))
                         for method in ("rollout", "lstsq")}, number=10, repeat=15)  # fmt: skip
    print(f"\n== fit time, 7 DOF, {N_SAMPLES} samples, {N_BASIS} basis (medians, each fit "
          "includes its own reproduction check)")  # fmt: skip
    for method, seconds in times.items():
        ratio = seconds / times["lstsq"]
        print(f"  {method:8} {seconds * 1e3:7.2f} ms  {ratio:5.2f}× the forcing-term fit's")


def ubot_reproduction() -> None:
    """Each fit method's reproduction of the uBot CB demonstration beside
    movement_primitives' DMP (module docstring); 50 and 100 Gaussians."""
    from movement_primitives.dmp import DMP as MPDMP

    import robots
    from cbopt.execution import retime, run_program
    from cbopt.sim import Simulator
    from cbopt.tasks import box
    from cbopt.world import World

    robot, world = robots.load("ubot"), World.ubot_box_task()
    demo = run_program(box.BoxTask(robot, world).program(), Simulator(robot, world))
    shown = retime(demo, robot, "arms", box.RETIME).trajectory
    t, x = shown.t - shown.t[0], shown.q
    print(f"\n== uBot box task CB demonstration: {shown.n_dof} joints, {shown.duration:.2f} s, "
          f"{shown.n_steps} samples (uneven); reproduction at the samples, rad")  # fmt: skip
    print(f"{'':36}{'RMSE':>10}  {'max':>8}  {'fit time':>9}")
    n_dof = shown.n_dof
    fits: dict[str, Callable[[int], DMP]] = {
        "cbopt rollout fit": lambda k: DMP(n_dof, k).fit(shown, reproduction_tol=10.0),
        "cbopt forcing fit, recorded ẋ ẍ": lambda k: DMP(n_dof, k).fit(
            shown, method="lstsq", reproduction_tol=10.0),
        "cbopt forcing fit, spline ẋ ẍ": lambda k: DMP(n_dof, k).fit(
            shown.t, shown.q, method="lstsq", reproduction_tol=10.0),
    }  # fmt: skip
    for n_basis in (50, 100):
        for label, fit in fits.items():
            seconds = interleaved({"fit": lambda f=fit, k=n_basis: f(k)}, number=1, repeat=3)
            roll = fit(n_basis).rollout(dt=1e-3)
            error = np.column_stack([np.interp(t, roll.t, c) for c in roll.x.T]) - x
            print(f"{label + f', {n_basis}':36}{np.sqrt(np.mean(error**2)):10.2e}  "
                  f"{np.abs(error).max():8.3f}  {seconds['fit'] * 1e3:7.1f}ms")  # fmt: skip

        def peer(k=n_basis) -> MPDMP:
            dmp = MPDMP(n_dims=shown.n_dof, execution_time=float(t[-1]), dt=1e-3,
                        n_weights_per_dim=k, smooth_scaling=True)  # fmt: skip
            dmp.imitate(t, x)
            return dmp

        seconds = interleaved({"fit": peer}, number=1, repeat=3)["fit"]
        times, y = peer().open_loop()
        error = np.column_stack([np.interp(t, times, c) for c in y.T]) - x
        print(f"{f'movement_primitives DMP, {n_basis}':36}{np.sqrt(np.mean(error**2)):10.2e}  "
              f"{np.abs(error).max():8.3f}  {seconds * 1e3:7.1f}ms")  # fmt: skip


if __name__ == "__main__":
    main()
