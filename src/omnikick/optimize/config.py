"""A study's configuration and the files of its folder."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from omnikick.errors import ParameterError
from omnikick.kick.parameters import KickParameters
from omnikick.optimize.objectives import DEFAULT_CONTROL_DT_S, get_objective
from omnikick.optimize.spaces import get_space
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile, servo_profile

JOURNAL_FILE = "journal.log"
LOCK_FILE = "study.lock"
BEST_PARAMS_FILE = "best_params.toml"
SUMMARY_FILE = "summary.json"
CONVERGENCE_PLOT = "convergence.png"
STUDY_NAME = "omnikick"
#: The options a study folder is bound to: resuming it with others is refused.
CONFIG_KEYS = ("space", "objective", "seed", "robust", "direction_deg", "base_params", "servos",
               "extra_directions_deg", "control_dts_s")


@dataclass
class StudyConfig:
    """What to optimize and how; the defaults are the command line's.

    Attributes:
        space: Parameter space name (:data:`~omnikick.optimize.spaces.SPACES`).
        trials: Total COMPLETE trials the study must hold at the end (the seed trial included).
        study_dir: The study folder (storage, lock, outputs); created if missing.
        objective: Objective name (:data:`~omnikick.optimize.objectives.OBJECTIVES`).
        seed: Seed of the sampler and of the simulator.
        robust: Episodes per candidate (K of ``--robust``), >= 1.
        workers: Evaluations in flight: local processes (default: all cores), or
            Dask tasks (default: the cluster's threads).
        storage: An RDB URL; None for the journal file in ``study_dir``.
        dask_address: Address of an existing Dask scheduler, or None for local evaluation.
        params: The seed (starting) parameters; package defaults if None.
        direction_deg: Kick direction [deg]; the ball is where the planner puts it.
        popsize: CMA-ES population (NSGA-II: generation size); the sampler's default if None.
        progress: Show a tqdm progress bar on stderr (when stderr is a terminal).
        outputs: Write best parameters, summary and plot into ``study_dir``.
        servos: The simulated servo profiles (or their names): the nominal episode runs the first, robust
            episode k (``robust`` > 1) the k-th of the list, cycling, so that a robust study over several
            profiles meets each of them.
        extra_directions_deg: More kick directions [deg] for the robust episodes: with the directions
            ``(direction_deg, *extra_directions_deg)`` (D of them) and S servo profiles, episode k kicks
            towards direction ``(k // S) % D`` on profile ``k % S``, so that ``robust`` = S × D meets every
            pair once (:attr:`directions_deg`). Empty (default): every episode kicks towards ``direction_deg``.
        control_dts_s: The control periods [s] (whole numbers of the simulator's 2 ms step, 2 to 50 ms): the
            nominal episode runs the first, episode k the ``(k % S + k // S) % P``-th, so that every profile and
            every direction meets every period (default: 10 ms only).

    """

    space: str
    trials: int
    study_dir: Path
    objective: str = "distance"
    seed: int = 0
    robust: int = 1
    workers: int | None = None
    storage: str | None = None
    dask_address: str | None = None
    params: KickParameters | None = None
    direction_deg: float = 0.0
    popsize: int | None = None
    progress: bool = True
    outputs: bool = True
    servos: tuple[str | ServoProfile, ...] = field(default=(DEFAULT_SERVO,))
    extra_directions_deg: tuple[float, ...] = ()
    control_dts_s: tuple[float, ...] = (DEFAULT_CONTROL_DT_S,)

    def __post_init__(self) -> None:
        self.study_dir = Path(self.study_dir)
        if not self.servos:
            raise ParameterError("servos must name at least one servo profile", field="servos")
        self.servos = tuple(servo_profile(s) for s in self.servos)
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise ParameterError(f"trials must be an integer >= 1, got {self.trials!r}", field="trials")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}", field="seed")
        if self.robust < 1:
            raise ParameterError(f"robust episodes must be >= 1, got {self.robust}", field="robust")
        if self.workers is not None and self.workers < 1:
            raise ParameterError(f"workers must be >= 1, got {self.workers}", field="workers")
        if self.popsize is not None and self.popsize < 2:
            raise ParameterError(f"population size must be >= 2, got {self.popsize}", field="popsize")
        self.extra_directions_deg = tuple(float(d) for d in self.extra_directions_deg)
        for direction in self.directions_deg:
            if not math.isfinite(direction):
                raise ParameterError(f"direction must be finite, got {direction}", field="direction_deg")
        if self.extra_directions_deg and self.robust <= len(self.servos):
            raise ParameterError(f"more than one --direction needs --robust K above the {len(self.servos)} servo "
                                 f"profile(s), up to {len(self.servos) * len(self.directions_deg)} to meet every "
                                 f"profile in every direction; got {self.robust}: only the first direction would run",
                                 field="robust")
        from omnikick.sim.simulation import is_control_period

        self.control_dts_s = tuple(float(dt) for dt in self.control_dts_s)
        if not self.control_dts_s:
            raise ParameterError("control_dts_s must name at least one control period", field="control_dts_s")
        for dt in self.control_dts_s:
            if not is_control_period(dt):
                raise ParameterError(f"control period must be a multiple of 0.002 s between 0.002 and 0.05 s, "
                                     f"got {dt}", field="control_dts_s")
        if len(self.control_dts_s) > 1 and self.robust < len(self.control_dts_s):
            raise ParameterError(f"{len(self.control_dts_s)} control periods need --robust K of at least "
                                 f"{len(self.control_dts_s)}; got {self.robust}: only the first would run",
                                 field="robust")
        get_space(self.space)
        get_objective(self.objective)

    @property
    def directions_deg(self) -> tuple[float, ...]:
        """Every kick direction of the study [deg]: ``direction_deg`` (the nominal episode's) first."""
        return (float(self.direction_deg), *self.extra_directions_deg)
