"""``omnikick bench``: the speed figures, measured with ``time.perf_counter``.

* ``tick_us_median``, ``tick_us_p99``: wall time of ``KickEngine.step`` [µs] over
  every tick of a whole forward kick, closed loop with the simulator; only the
  ``step`` calls are timed. A first, untimed kick warms up caches and allocators.
* ``episode_cost_ratio``: wall time of one ``run_kick`` episode (engine and
  simulator construction, planning, control, sensors, metrics) divided by the
  wall time of ``mujoco.mj_step`` alone on the same model for the same simulated
  time with constant controls (the physics floor); the medians of 5 alternating
  timings of each (``episode_cost_ratio_min``/``_max``: the range of the 5 pairs).
  ``plan_wall_s`` is the part of it spent building the engine and planning.
  The robot's simulated time (``simulated_s``) ends when it stands still after the kick;
  a ball still rolling then is finished by a ball-only model, which the episode's wall
  time includes.
* ``episode_cost_physics_s``: the episode's wall time ÷ the wall time of bare ``mj_step``
  for one simulated second (``physics_wall_per_sim_s``): how many seconds of bare physics
  one episode costs.
* ``physics_floor_evals_per_s``: the episodes per second that bare physics alone would
  allow on ``eval_workers`` workers: workers ÷ (``simulated_s`` × ``physics_wall_per_sim_s``).
* ``evals_per_s``: kick episodes per second with a process pool of
  ``os.cpu_count()`` workers running ``episodes`` episodes (default 4 × cores),
  once every worker has imported the simulator and run one untimed kick, as a study's
  long-lived workers have (``worker_warmup_s``: how long that took, pool start included).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

#: The keys DESIGN §7 fixes, printed first.
BENCH_KEYS: tuple[str, ...] = ("tick_us_median", "tick_us_p99", "episode_cost_ratio", "evals_per_s",
                               "episode_cost_physics_s", "physics_floor_evals_per_s")
_FORWARD_KICK_DEG = 0.0
_MAX_KICK_TICKS = 100_000  # a guard against an engine that never reports done


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (else ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    """CPU model, core count, Python, MuJoCo and NumPy versions."""
    import mujoco

    return {"cpu_model": cpu_model(), "cpu_count": os.cpu_count() or 1, "python_version": platform.python_version(),
            "mujoco_version": mujoco.__version__, "numpy_version": np.__version__, "platform": platform.platform()}


def time_engine_ticks(direction_deg: float = _FORWARD_KICK_DEG) -> np.ndarray:
    """Wall times [µs] of every ``KickEngine.step`` call of one kick, closed loop in the simulator, (n,)."""
    from omnikick.interface import JointCommand
    from omnikick.kick.engine import KickEngine
    from omnikick.kick.phases import Phase
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import SETTLE_S
    from omnikick.sim.simulation import Simulation

    engine = KickEngine()
    plan = engine.start(KickRequest(direction_deg))
    sim = Simulation(control_dt_s=engine.dt, ball_xy=(float(plan.ball_xy_m[0]), float(plan.ball_xy_m[1])))
    sim.reset(engine.stand_q)
    sim.apply(JointCommand(engine.stand_q.copy(), np.ones_like(engine.stand_q), Phase.IDLE.value))
    for _ in range(int(round(SETTLE_S / engine.dt))):
        sim.step()
    clock = time.perf_counter
    ticks: list[float] = []
    for _ in range(_MAX_KICK_TICKS):
        sensors = sim.read_sensors()
        start = clock()
        command = engine.step(sensors)
        ticks.append(clock() - start)
        sim.apply(command)
        sim.step()
        if command.done:
            break
    return np.array(ticks) * 1e6


def plan_cost(direction_deg: float = _FORWARD_KICK_DEG) -> float:
    """Wall time [s] of building a :class:`KickEngine` and planning one kick (kick limits included)."""
    from omnikick.kick.engine import KickEngine
    from omnikick.kick.planner import KickRequest

    start = time.perf_counter()
    KickEngine().start(KickRequest(direction_deg))
    return time.perf_counter() - start


def episode_cost(repeats: int = 5) -> dict[str, float]:
    """Wall time of a forward-kick episode, of bare ``mj_step`` for its simulated time, and their ratio.

    Each is timed ``repeats`` times, alternating (an episode, then the bare loop), and the
    ratio is that of the medians: one pair of timings on a busy machine can be off by 2×.
    """
    import mujoco

    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick
    from omnikick.sim.simulation import Simulation

    sims: list[Simulation] = []

    def factory(*args: Any, **kwargs: Any) -> Simulation:
        sim = Simulation(*args, **kwargs)
        sims.append(sim)
        return sim

    episodes: list[float] = []
    physics: list[float] = []
    simulated_s = 0.0
    step = mujoco.mj_step
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        run_kick(KickRequest(_FORWARD_KICK_DEG), sim_factory=factory)
        episodes.append(time.perf_counter() - start)
        sim = sims[-1]
        simulated_s = sim.time_s
        bare = Simulation(control_dt_s=sim.control_dt_s, ball_xy=sim.ball_xy)
        bare.reset()
        model, data = bare.model, bare.data  # reset() left the controls at the stand pose; they stay constant
        steps = int(round(simulated_s / model.opt.timestep))
        start = time.perf_counter()
        for _ in range(steps):
            step(model, data)
        physics.append(time.perf_counter() - start)
        sims.clear()
    episode_s, physics_s = statistics.median(episodes), statistics.median(physics)
    ratios = [e / p for e, p in zip(episodes, physics, strict=True) if p > 0]
    per_sim_s = physics_s / simulated_s if simulated_s > 0 else float("nan")
    return {"episode_wall_s": episode_s, "physics_wall_s": physics_s, "simulated_s": simulated_s,
            "episode_cost_ratio": episode_s / physics_s if physics_s > 0 else float("inf"),
            "physics_wall_per_sim_s": per_sim_s,
            "episode_cost_physics_s": episode_s / per_sim_s if per_sim_s > 0 else float("inf"),
            "episode_cost_ratio_min": min(ratios, default=float("inf")),
            "episode_cost_ratio_max": max(ratios, default=float("inf")),
            "episode_cost_repeats": float(len(episodes))}


def _warm_worker() -> None:
    """A pool worker's initializer: import the simulator and the engine and run one untimed kick.

    A fresh process pays once for its imports and for loading the compiled kernels (about a second
    here); a study's workers pay it once for hundreds of trials, so the timed episodes do not.
    """
    _episode_worker(_FORWARD_KICK_DEG)


def _worker_pid(pause_s: float) -> int:
    """The worker's process id, after ``pause_s`` (so that each worker takes one of a batch)."""
    time.sleep(pause_s)
    return os.getpid()


def _episode_worker(direction_deg: float) -> float:
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick

    return float(run_kick(KickRequest(direction_deg)).metrics["ball_distance_m"])


def evals_per_second(episodes: int | None = None, workers: int | None = None) -> dict[str, float]:
    """Episodes per second [1/s] of a pool of ``workers`` (default all cores) running ``episodes`` kicks.

    Every worker first runs :func:`_warm_worker` (``worker_warmup_s``: the wall time until all have);
    then the ``episodes`` (default 4 per worker) are timed.
    """
    workers = workers or os.cpu_count() or 1
    episodes = episodes or 4 * workers
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, initializer=_warm_worker) as pool:
        # a worker runs a task only once its initializer is done: one task on each, and all are warm
        pids = set(pool.map(_worker_pid, [0.2] * workers))
        warmup = time.perf_counter() - start
        start = time.perf_counter()
        list(pool.map(_episode_worker, [_FORWARD_KICK_DEG] * episodes))
        wall = time.perf_counter() - start
    return {"evals_per_s": episodes / wall, "eval_workers": workers, "eval_episodes": episodes,
            "eval_workers_warmed": len(pids), "worker_warmup_s": warmup}


def run_bench(episodes: int | None = None, progress: bool = True) -> dict[str, Any]:
    """All benchmark figures and the machine they were measured on (``progress`` notes on stderr)."""

    def note(text: str) -> None:
        if progress:
            print(f"bench: {text}", file=sys.stderr, flush=True)

    note("warm-up kick")
    time_engine_ticks()
    note("timing KickEngine.step over a forward kick")
    ticks = time_engine_ticks()
    note("timing one episode against bare mj_step")
    cost = episode_cost()
    cost["plan_wall_s"] = plan_cost()
    note("episodes per second on all cores")
    evals = evals_per_second(episodes)
    return {
        "tick_us_median": float(statistics.median(ticks)),
        "tick_us_p99": float(np.percentile(ticks, 99)),
        "episode_cost_ratio": cost["episode_cost_ratio"],
        "evals_per_s": evals["evals_per_s"],
        "episode_cost_physics_s": cost["episode_cost_physics_s"],
        "physics_floor_evals_per_s": evals["eval_workers"] / (cost["simulated_s"] * cost["physics_wall_per_sim_s"]),
        "tick_us_max": float(ticks.max()),
        "ticks": int(ticks.size),
        **{k: v for k, v in cost.items() if k not in ("episode_cost_ratio", "episode_cost_physics_s")},
        "eval_workers": evals["eval_workers"],
        "eval_episodes": evals["eval_episodes"],
        "eval_workers_warmed": evals["eval_workers_warmed"],
        "worker_warmup_s": evals["worker_warmup_s"],
        **machine_info(),
    }
