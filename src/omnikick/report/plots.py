"""Plots of a kick episode (the paper's Fig. 6) and of a direction sweep (a polar kick map).

matplotlib is an optional dependency (``pip install 'omnikick[plot]'``), imported
when a plot is drawn. Figures are built with the object-oriented API on an Agg
canvas (no pyplot, no global figure state, no display needed) and returned, so
callers and tests can inspect them. All positions are in the ground frame G
(origin on the floor midway between the soles, x forward, y left) [m].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from io import BytesIO
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from omnikick._optional import require
from omnikick.errors import OmnikickError, ParameterError
from omnikick.kick.parameters import KickParameters, default_parameters
from omnikick.kick.planner import BALL_RADIUS_M
from omnikick.report.atomic import check_folder
from omnikick.robot.nao import JOINT_NAMES, RobotModel, Side, Sole, nao_h25
from omnikick.trajectory.via_spline import ViaPointTrajectory

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from omnikick.runs.episode import EpisodeResult

PLOT_FORMATS = (".png", ".pdf", ".svg")
_SEGMENT_SAMPLES = 60


#: Margin around the foot's path in the 3-D panel [m].
_MARGIN_3D_M = 0.01
#: The narrowest horizontal side of the 3-D panel's box [m].
_MIN_SPAN_3D_M = 0.08


def check_plot_path(path: str | Path) -> Path:
    """``path`` as a Path if its extension is a supported format, its folder writable and matplotlib installed."""
    file = Path(path)
    if file.suffix.lower() not in PLOT_FORMATS:
        raise ParameterError(f"plot file {file} must end in one of {', '.join(PLOT_FORMATS)}", field="plot")
    check_folder(file, "plot file")
    require("matplotlib", "plot", "plotting (--plot)")
    return file


def _new_figure(width_in: float, height_in: float) -> Figure:
    """A pyplot-free figure on an Agg canvas."""
    require("matplotlib", "plot", "plotting (--plot)")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path | None) -> None:
    if path is None:
        return
    file = check_plot_path(path)
    try:
        fig.savefig(file, dpi=110)
    except OSError as error:
        raise OmnikickError(f"cannot write plot file {file}: {error}") from None


def sole_outline(sole: Sole, side: Side, origin: np.ndarray, yaw_rad: float = 0.0) -> np.ndarray:
    """Closed outline (5, 2) of a sole rectangle in G, the sole frame at ``origin`` (≥2,) with heading ``yaw_rad``.

    The left sole spans x ∈ [−back, front], y ∈ [−inner, outer] in its own frame;
    the right sole is its mirror image.
    """
    left = sole.outer_m if side == "left" else sole.inner_m
    right = sole.inner_m if side == "left" else sole.outer_m
    local = np.array([[sole.front_m, left], [sole.front_m, -right], [-sole.back_m, -right],
                      [-sole.back_m, left], [sole.front_m, left]])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(origin, dtype=float)[:2]


def _single_support_spans(times: np.ndarray, single: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals [s] where ``single`` (n,) bool is true."""
    spans: list[tuple[float, float]] = []
    start: float | None = None
    for t, flag in zip(times, single, strict=True):
        if flag and start is None:
            start = float(t)
        elif not flag and start is not None:
            spans.append((start, float(t)))
            start = None
    if start is not None:
        spans.append((start, float(times[-1])))
    return spans


def _shade(ax: Axes, spans: Sequence[tuple[float, float]]) -> None:
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="0.85", zorder=0, label="single support" if k == 0 else None)


def plot_kick(result: EpisodeResult, params: KickParameters | None = None, path: str | Path | None = None,
              robot: RobotModel | None = None) -> Figure:
    """Draw the paper's Fig. 6 for one recorded episode and save it to ``path`` (format by extension).

    Subplots: (a) ZMP x measured (FSR) vs reference over time, single support
    shaded, the foot's first touch of the ball marked; (b) the same for y; (c) CoM
    x, y: the controller's target vs ground truth; (d) CoM velocity by finite
    differences of both; (e) the kick-foot trajectory in 3-D: the two cubic
    segments, the via-point, the true sole path and the ball; (f) the floor seen
    from above: kick limits, both soles, the ball and the planned path; (g) the kick
    leg's hip, knee and ankle pitch servos: torque ÷ stall torque against speed ÷
    no-load speed, every tick, and the strike as planned (lines), inside the servo profile's
    envelope (the DC motor's torque–speed line and current limit, or a position servo's torque ceiling).

    Args:
        result: an episode run with ``record=True``.
        params: the kick parameters the episode ran with (package defaults if None).
        path: where to save (.png, .pdf, .svg), or None to only return the figure.
        robot: the robot table for the sole outlines (NAO H25 V6 if None).

    Returns:
        The figure (7 axes, in the order a–g).

    """
    trace = result.trace
    if trace is None or not trace.time_s:
        raise OmnikickError("the episode has no trace to plot; run it with run_kick(..., record=True)")
    params = params or default_parameters()
    robot = robot or nao_h25()
    plan = result.plan
    t = np.asarray(trace.time_s)
    tel = trace.telemetry
    zmp_ref = np.array([x.zmp_ref for x in tel])
    zmp_meas = np.array([x.zmp_measured if x.zmp_measured is not None else (np.nan, np.nan) for x in tel])
    com_target = np.array([x.com_target for x in tel])
    com_true = np.asarray(trace.com_true)[:, :2]
    sole_true = np.asarray(trace.kick_sole_true)
    ball = np.asarray(trace.ball)
    single = np.array([x.phase.single_support for x in tel])
    spans = _single_support_spans(t, single)
    touch = next((float(t[i]) for i, touched in enumerate(trace.ball_touch) if touched), None)

    fig = _new_figure(21.0, 9.5)
    m = result.metrics
    fig.suptitle(f"Kick towards {float(m.get('direction_deg', plan.request.direction_deg)):.0f}° with the "
                 f"{plan.kick_side} foot ({plan.surface}): ball {float(m['ball_distance_m']):.2f} m at "
                 f"{float(m['ball_direction_deg']):.1f}°, fell: {'yes' if m['fell'] else 'no'}")

    for index, (axis, label) in enumerate((("x", "(a)"), ("y", "(b)"))):
        ax = fig.add_subplot(2, 4, index + 1)
        _shade(ax, spans)
        ax.plot(t, zmp_ref[:, index], "k--", label="reference")
        ax.plot(t, zmp_meas[:, index], color="tab:blue", lw=1.0, label="measured (FSR)")
        if touch is not None:  # the impact: a read there may catch its few milliseconds' jump, or not
            ax.axvline(touch, color="tab:orange", lw=0.8, ls=":", label="ball touch")
        ax.set(title=f"{label} ZMP {axis}", xlabel="time [s]", ylabel=f"ZMP {axis} [m]")
        ax.legend(loc="best", fontsize="small")

    ax = fig.add_subplot(2, 4, 3)
    for index, (axis, colour) in enumerate((("x", "tab:red"), ("y", "tab:green"))):
        ax.plot(t, com_target[:, index], "--", color=colour, label=f"target {axis}")
        ax.plot(t, com_true[:, index], color=colour, lw=1.0, label=f"ground truth {axis}")
    ax.set(title="(c) CoM position", xlabel="time [s]", ylabel="CoM [m]")
    ax.legend(loc="best", fontsize="small")

    ax = fig.add_subplot(2, 4, 5)
    if len(t) >= 2:
        v_target = np.gradient(com_target, t, axis=0)
        v_true = np.gradient(com_true, t, axis=0)
        for index, (axis, colour) in enumerate((("x", "tab:red"), ("y", "tab:green"))):
            ax.plot(t, v_target[:, index], "--", color=colour, label=f"target {axis}")
            ax.plot(t, v_true[:, index], color=colour, lw=1.0, label=f"ground truth {axis}")
    ax.set(title="(d) CoM velocity (finite differences)", xlabel="time [s]", ylabel="CoM velocity [m/s]")
    ax.legend(loc="best", fontsize="small")

    spline = ViaPointTrajectory.from_fractions(plan.retraction_m, plan.end_m, plan.duration_s,
                                               params.kick.percent, params.via_fractions)
    seg1 = spline.position(np.linspace(0.0, spline.via_time_s, _SEGMENT_SAMPLES))
    seg2 = spline.position(np.linspace(spline.via_time_s, spline.duration_s, _SEGMENT_SAMPLES))
    ball0 = np.array([plan.ball_xy_m[0], plan.ball_xy_m[1], BALL_RADIUS_M])

    ax3: Any = fig.add_subplot(2, 4, 6, projection="3d")
    ax3.plot(*seg1.T, color="tab:orange", lw=2.0, label="cubic 1 (p0 → via)")
    ax3.plot(*seg2.T, color="tab:purple", lw=2.0, label="cubic 2 (via → pf)")
    ax3.scatter(*spline.pv, color="k", marker="D", s=30, label="via-point")
    ax3.plot(*sole_true.T, color="tab:blue", lw=0.8, label="true sole path")
    ax3.scatter(*ball0, color="0.3", s=80, label="ball (start)")
    ax3.plot(*ball.T, color="0.5", lw=0.8, ls=":", label="ball path")
    # equal scaling, tight around the foot's path and the ball: each axis spans its data (plus 1 cm)
    # and the box's sides are in the same proportions, so a 5 cm high swing looks 5 cm high
    reach = np.vstack([seg1, seg2, sole_true, ball0[None, :] + [[0.0, 0.0, BALL_RADIUS_M]]])
    low, high = reach.min(axis=0) - _MARGIN_3D_M, reach.max(axis=0) + _MARGIN_3D_M
    low[2] = 0.0  # from the floor
    for k in (0, 1):  # a straight swing would make a sliver of a box: at least _MIN_SPAN_3D_M wide
        grow = max(_MIN_SPAN_3D_M - (high[k] - low[k]), 0.0) / 2.0
        low[k], high[k] = low[k] - grow, high[k] + grow
    ax3.set_xlim(low[0], high[0])
    ax3.set_ylim(low[1], high[1])
    ax3.set_zlim(low[2], high[2])
    ax3.set_box_aspect(tuple(high - low))
    from matplotlib.ticker import MaxNLocator

    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax3.set(title="(e) kick-foot trajectory", xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax3.legend(loc="upper left", fontsize="x-small")

    ax = fig.add_subplot(2, 4, 7)
    outline = plan.limits.outline()
    ax.scatter(outline[:, 0], outline[:, 1], s=2, color="tab:gray", label=f"kick limits ({plan.kick_side} foot)")
    for side, origin in ((plan.support_side, plan.support_sole_m), (plan.kick_side, plan.kick_start_m)):
        rect = sole_outline(robot.sole, side, origin)
        ax.plot(rect[:, 0], rect[:, 1], color="k" if side == plan.support_side else "tab:blue",
                label=f"{side} sole ({'support' if side == plan.support_side else 'kick'})")
    contact = sole_outline(robot.sole, plan.kick_side, plan.contact_m, plan.foot_yaw_rad)
    ax.plot(contact[:, 0], contact[:, 1], color="tab:blue", ls="--", lw=0.8, label="kick sole at contact")
    path_xy = np.vstack([plan.lifted_m, plan.retraction_m, seg1, seg2, plan.lifted_m])[:, :2]
    ax.plot(path_xy[:, 0], path_xy[:, 1], color="tab:orange", lw=1.2, label="planned sole path")
    ax.add_patch(_circle(plan.ball_xy_m, BALL_RADIUS_M))
    d = plan.direction_rad
    ax.annotate("", xy=(plan.ball_xy_m[0] + 0.12 * math.cos(d), plan.ball_xy_m[1] + 0.12 * math.sin(d)),
                xytext=(plan.ball_xy_m[0], plan.ball_xy_m[1]), arrowprops={"arrowstyle": "->", "color": "tab:red"})
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(title="(f) kick limits and soles (floor, ground frame)", xlabel="x [m]", ylabel="y [m]")
    ax.legend(loc="best", fontsize="x-small")
    _servo_envelope(fig.add_subplot(2, 4, 4), trace, plan)
    _save(fig, path)
    return fig


def _servo_envelope(ax: Axes, trace: Any, plan: Any) -> None:
    """Panel (g): the kick leg's pitch servos in the torque–speed plane, normalized by their ratings.

    Dots: what the servos did, every tick; lines: the strike as the planner planned it.
    """
    kick_side = plan.kick_side
    speed, torque = np.asarray(trace.joint_speed), np.asarray(trace.joint_torque)
    w = np.linspace(-2.0, 2.0, 201)
    if trace.servo_kind == "dcmotor":  # the line τ = τs (1 − ω/ω0) both ways, capped by the current limit
        ax.plot(w, np.minimum(1.0, 1.0 - w), "k-", lw=1.0, label="envelope (torque–speed line, current limit)")
        ax.plot(w, np.maximum(-1.0, -1.0 - w), "k-", lw=1.0)
    else:
        ax.plot(w, np.ones_like(w), "k--", lw=1.0, label="envelope (torque ceiling)")
        ax.plot(w, -np.ones_like(w), "k--", lw=1.0)
    prefix = "L" if kick_side == "left" else "R"
    if speed.ndim == 2 and speed.shape[0] and trace.stall_torque_nm.size:
        for name, colour in (("HipPitch", "tab:red"), ("KneePitch", "tab:green"), ("AnklePitch", "tab:blue")):
            i = JOINT_NAMES.index(prefix + name)
            ax.scatter(speed[:, i] / trace.no_load_speed_radps[i], torque[:, i] / trace.stall_torque_nm[i], s=3,
                       color=colour, label=prefix + name)
    report = plan.envelope
    if report is not None and report.speed_ratio is not None and report.torque_ratio is not None:
        for k, (name, colour) in enumerate((("HipPitch", "tab:red"), ("KneePitch", "tab:green"),
                                            ("AnklePitch", "tab:blue"))):
            ax.plot(report.speed_ratio[:, 2 + k], report.torque_ratio[:, 2 + k], color=colour, lw=1.2, alpha=0.8,
                    label=f"{prefix}{name} planned (margin {report.margin:.2f})" if k == 0 else f"{prefix}{name} planned")
    ax.axhline(0.0, color="0.7", lw=0.5)
    ax.axvline(0.0, color="0.7", lw=0.5)
    ax.set(title="(g) kick leg servos: torque–speed", xlabel="speed / no-load speed [-]",
           ylabel="torque / stall torque [-]", xlim=(-1.6, 1.6), ylim=(-1.3, 1.3))
    ax.legend(loc="lower left", fontsize="x-small")


def _circle(centre: np.ndarray, radius: float) -> Any:
    from matplotlib.patches import Circle

    return Circle((float(centre[0]), float(centre[1])), radius, facecolor="0.9", edgecolor="0.3", label="ball")


def plot_sweep(results: Sequence[Mapping[str, Any]], path: str | Path | None = None) -> Figure:
    """Polar kick map of a sweep: ball distance [m] and direction error [deg] by requested direction.

    ``results`` are the metric dicts of :func:`omnikick.runs.episode.run_kick` (keys
    ``direction_deg``, ``ball_distance_m``, ``direction_error_deg``, ``fell``);
    entries without a distance (failed episodes) are left out. Direction 0 (ahead)
    points up and +90 (left) to the left, as seen from above the robot.
    """
    rows = [r for r in results if isinstance(r.get("ball_distance_m"), int | float)]
    rows.sort(key=lambda r: float(r["direction_deg"]))
    theta = np.radians([float(r["direction_deg"]) for r in rows])
    distance = np.array([float(r["ball_distance_m"]) for r in rows])
    error = np.array([np.nan if r.get("direction_error_deg") is None else float(r["direction_error_deg"])
                      for r in rows])
    fell = np.array([bool(r.get("fell")) for r in rows], dtype=bool)
    fig = _new_figure(11.0, 5.5)
    fig.suptitle("Kick map")
    for index, (values, title) in enumerate(((distance, "ball distance [m]"), (error, "|direction error| [deg]"))):
        ax: Any = fig.add_subplot(1, 2, index + 1, projection="polar")
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(1)
        grid = np.arange(-135, 181, 45)
        ax.set_thetagrids(grid % 360, [f"{g:+d}°" if g not in (0, 180) else f"{g}°" for g in grid])
        if len(theta):
            closed_t, closed_v = np.append(theta, theta[0]), np.append(values, values[0])
            ax.plot(closed_t, closed_v, color="tab:blue", lw=1.0)
            if (~fell).any():
                ax.scatter(theta[~fell], values[~fell], color="tab:blue", s=18, label="stood")
            if fell.any():
                ax.scatter(theta[fell], values[fell], color="tab:red", marker="x", s=40, label="fell")
            ax.legend(loc="lower right", fontsize="small")
        ax.set_title(title)
    _save(fig, path)
    return fig


def _finite_values(records: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """The finite values of ``key`` over ``records`` (missing, None and NaN left out)."""
    values = [r.get(key) for r in records]
    return np.array([float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)
                     and math.isfinite(v)])


def plot_stress(records: Sequence[Mapping[str, Any]], path: str | Path | None = None,
                tolerance_deg: float = 10.0) -> Figure:
    """Histograms of direction error [deg], ball distance [m] and maximal ZMP error [m]; fallen kicks in red.

    ``records`` are the kick records of :func:`omnikick.runs.stress.run_stress`; a dashed line marks
    ``tolerance_deg`` on the direction errors.
    """
    require("matplotlib", "plot", "plotting (--plot)")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = [dict(r) for r in records if "error" not in r]
    fig = Figure(figsize=(11.0, 3.4), layout="constrained")
    FigureCanvasAgg(fig)
    panels = (("direction_error_deg", "direction error [deg]"), ("ball_distance_m", "ball distance [m]"),
              ("zmp_error_max_m", "max ZMP error, single support [m]"))
    for ax, (key, label) in zip(fig.subplots(1, 3), panels, strict=True):
        stood, fell = _finite_values([r for r in rows if not r.get("fell")], key), _finite_values([r for r in rows if r.get("fell")], key)
        both = np.concatenate([stood, fell])
        bins = np.histogram_bin_edges(both, bins=20) if both.size else 10
        ax.hist([stood, fell], bins=bins, stacked=True, color=["tab:blue", "tab:red"], label=["stood", "fell"])
        if key == "direction_error_deg":
            ax.axvline(tolerance_deg, color="k", linestyle="--", linewidth=1)
        ax.set_xlabel(label)
        ax.set_ylabel("kicks")
    fig.axes[0].legend()
    fig.suptitle(f"stress: {len(rows)} kicks, {sum(bool(r.get('fell')) for r in rows)} falls")
    if path is not None:
        from omnikick.report.atomic import write_bytes_atomic

        file = check_plot_path(path)
        buffer = BytesIO()
        fig.savefig(buffer, format=file.suffix.lstrip(".").lower(), dpi=120)
        write_bytes_atomic(file, buffer.getvalue())
    return fig


def plot_transfer(records: Sequence[Mapping[str, Any]], path: str | Path | None = None) -> Figure:
    """Ball distance by kick direction, one line per servo profile, for each control period (perturbations off).

    ``records`` are the kicks of :func:`omnikick.runs.transfer.run_transfer`; a fallen kick is a red cross on its
    profile's line, a perturbed kick is left out.
    """
    rows = [dict(r) for r in records if "error" not in r and not r.get("perturb")]
    periods = sorted({float(r["control_dt_s"]) for r in rows}) or [0.01]
    fig = _new_figure(6.0 * len(periods), 4.5)
    axes = fig.subplots(1, len(periods), squeeze=False)[0]
    servos = list(dict.fromkeys(str(r["servo"]) for r in rows))
    for ax, period in zip(axes, periods, strict=True):
        for name in servos:
            mine = sorted((r for r in rows if r["servo"] == name and float(r["control_dt_s"]) == period),
                          key=lambda r: float(r["direction_deg"]))
            x = [float(r["direction_deg"]) for r in mine]
            y = [float(r["ball_distance_m"]) for r in mine]
            ax.plot(x, y, marker="o", markersize=3, label=name)
            fallen = [(a, b) for a, b, r in zip(x, y, mine, strict=True) if r.get("fell")]
            if fallen:
                ax.plot(*zip(*fallen, strict=True), linestyle="none", marker="x", markersize=8, color="tab:red")
        ax.set_xlabel("kick direction [deg]")
        ax.set_ylabel("ball distance [m]")
        ax.set_title(f"control period {period * 1000:.0f} ms (red x: fell)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    _save(fig, path)
    return fig
