"""The references a kick's ticks follow: the ZMP the preview tracks, the ZMP desired, the torso yaw.

Made at planning time (:meth:`omnikick.kick.engine.KickEngine.start`): the desired ZMP moves
onto the support foot during the shift and back during the shift back (:func:`zmp_references`);
the tracked one is that, corrected for the whole-body ZMP of the planned motion; the torso yaw
comes from the planning dry run (:mod:`omnikick.kick.dry_run`). A recovery step rewrites them
from its tick on (:meth:`ZmpReferences.hold_for_step`).
"""

from __future__ import annotations

import numpy as np

from omnikick.balance.preview import PreviewController, PreviewGains
from omnikick.kick.phases import Phase, PhaseTimeline, smoothstep
from omnikick.kick.stages.foot_aids import shift_progress


def finite_reference(zref: np.ndarray) -> bool:
    """A ZMP reference the preview can take unchecked: a finite float array of shape (M ≥ 1, 2)."""
    return bool(zref.ndim == 2 and zref.shape[0] > 0 and zref.shape[1] == 2 and zref.dtype == np.float64
                and np.isfinite(zref).all())


def zmp_references(times: np.ndarray, timeline: PhaseTimeline, home: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Planned ZMP (n, 2) [m] at kick ``times`` (n,) [s]: to the support foot during the shift, back after.

    From ``home`` (2,) to ``support`` (2,) during the shift and back during the shift back, each
    a :func:`~omnikick.kick.stages.foot_aids.shift_progress`.
    """
    shift, back = timeline.duration_of(Phase.SHIFT), timeline.duration_of(Phase.SHIFT_BACK)
    t_back = timeline.start_of(Phase.SHIFT_BACK)
    s = np.array([shift_progress(t, shift) if t < t_back else 1.0 - shift_progress(t - t_back, back)
                  for t in times.tolist()])
    return np.asarray(home + s[:, None] * (support - home))


def constant_runs(zref: np.ndarray, n_preview: int) -> np.ndarray:
    """Per tick, whether the reference stays constant over the whole preview from there, (n,) bool."""
    same = np.all(np.abs(np.diff(zref, axis=0)) < 1e-12, axis=1)
    run = np.zeros(len(zref) + 1, dtype=int)  # length of the constant run starting at k
    run[-2:] = n_preview  # past the end the reference stays where it ends
    for k in range(len(same) - 1, -1, -1):
        run[k] = run[k + 1] + 1 if same[k] else 0
    return run[: len(zref)] >= n_preview


class ZmpReferences:
    """The tracked ZMP (M, 2), the desired ZMP (M, 2) and the torso yaw (n,) of a kick, per tick.

    Args:
        tracked: what the preview tracks [m].
        desired: the ZMP the feedback aims at [m].
        yaw: torso yaw per tick [rad].
        gains: the preview's gains (its horizon).

    """

    def __init__(self, tracked: np.ndarray, desired: np.ndarray, yaw: np.ndarray, gains: PreviewGains) -> None:
        self.gains = gains
        self.tracked = tracked
        self.desired = desired
        self.yaw = yaw
        self._feedforwards = np.zeros((0, 2))  # per row, Σ f_i p_ref(k + i) ...
        self._has_feedforward = np.zeros(0, dtype=bool)  # ... where there is one
        self._update()

    def _update(self, first: int = 0) -> None:
        """The derived arrays, from row ``first`` on."""
        self.constant = constant_runs(self.tracked, self.gains.n_preview)  # (M,) bool
        self.finite = finite_reference(self.tracked)
        # each row's feedforward, worked out at planning time rather than on the control path
        m = len(self.tracked)
        done = self._feedforwards[:first]
        self._feedforwards = np.vstack([done, np.zeros((m - len(done), 2))])
        self._has_feedforward = np.concatenate([self._has_feedforward[:first], np.zeros(m - len(done), dtype=bool)])
        first = len(done)
        if self.finite and m > first:
            # Σ f_i p_ref(k + i) for every row at once, over the reference from k + 1 with its last row held;
            # a row whose preview is constant takes f_sum · p_ref(k) (as the controller's step_constant)
            n, f = self.gains.n_preview, self.gains.f
            held = np.vstack([self.tracked, np.repeat(self.tracked[-1:], n, axis=0)])
            windows = np.lib.stride_tricks.sliding_window_view(held[first + 1:], n, axis=0)  # (m − first, 2, n)
            rows = windows @ f
            constant = self.constant[first:]
            rows[constant] = self.gains.f_sum * self.tracked[first:][constant]
            self._feedforwards[first:] = rows
            self._has_feedforward[first:] = True
            if not constant[-1]:  # the last row previews nothing: the controller would reject its empty slice
                self._has_feedforward[m - 1] = False

    @classmethod
    def empty(cls, gains: PreviewGains) -> ZmpReferences:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(1), gains)

    def tick_index(self, tick: int) -> int:
        """The row of ``tick``: past the end the references stay where they end."""
        return min(tick, len(self.tracked) - 1)

    def yaw_at(self, k: int) -> float:
        return float(self.yaw[min(k, len(self.yaw) - 1)])

    def advance(self, preview: PreviewController, k: int) -> None:
        """One preview step at row ``k`` on the tracked reference previewed from ``k + 1``."""
        if self.constant[k]:
            preview.step_constant(self.tracked[k])
            return
        ref = self.tracked[k + 1: k + 1 + self.gains.n_preview]
        if self.finite and len(ref):
            preview.advance_checked(ref)
        else:
            preview.step(ref)

    def feedforward(self, k: int) -> np.ndarray | None:
        """``Σ f_i p_ref(k + i)`` (2,) at row ``k`` of a finite reference, worked out when the reference was made.

        None where the preview would reject the slice (empty).
        """
        return self._feedforwards[k] if self._has_feedforward[k] else None

    def hold_for_step(self, k: int, ticks: tuple[int, int], middle: np.ndarray, dt: float, shift_s: float) -> None:
        """From row ``k``: hold while the kick foot steps, then move to ``middle`` (2,) [m].

        ``ticks``: the step's ``(land_ticks, end_tick)``. The move takes ``shift_s`` [s]
        (``recovery.shift_s``); the plan's whole-body correction
        ends, and the references reach past ``end_tick`` by the preview's horizon.
        """
        land_ticks, end_tick = ticks
        n_total = max(len(self.tracked), end_tick + self.gains.n_preview + 2)
        if n_total > len(self.tracked):
            pad = n_total - len(self.tracked)
            self.tracked = np.vstack([self.tracked, np.repeat(self.tracked[-1:], pad, axis=0)])
            self.desired = np.vstack([self.desired, np.repeat(self.desired[-1:], pad, axis=0)])
        if n_total > len(self.yaw):
            self.yaw = np.concatenate([self.yaw, np.repeat(self.yaw[-1:], n_total - len(self.yaw))])
        now = self.tracked[k].copy()
        s = np.array([smoothstep(((j - k) * dt - land_ticks * dt) / shift_s) for j in range(k, n_total)])
        self.tracked[k:] = self.desired[k:] = now + s[:, None] * (middle - now)
        self.yaw[k:] = self.yaw[min(k, len(self.yaw) - 1)]
        self._update(k)
