"""Figures of one closed-loop run (a :class:`vpf_qp.sim.Trajectory`), after the paper's.

One function per figure; each writes ``<stem>.png`` and ``<stem>.svg`` and returns both
paths. Figures are rendered through matplotlib's Agg canvas directly (no pyplot, no display,
no global backend switch), so the module is safe in headless processes and in notebooks.

* :func:`velocity_profile` -- end-effector speed vs time (Figure 6b);
* :func:`joint_velocities` -- joint velocities vs time (Figures 6c, 8, 9c);
* :func:`joint_angles` -- joint angles vs time (Figures 7b-c, 9b);
* :func:`distance` -- distance to the nearest obstacle with d_safe, d_s, d_f (Figure 15c);
* :func:`path_3d` -- end-effector path, obstacles at a few instants, virtual targets
  (Figures 7a, 9a, 14);
* :func:`comparison` -- distance and speed of several runs overlaid;
* :func:`field_comparison` -- distance, repulsion on/off and joint speed of several runs
  (Figure 9, with and without the virtual target);
* :func:`figures` -- the five single-run figures at once.

The detour of the oscillation handler (rows where ``mode == "detour"``) is shaded on the time
plots and drawn in its own colour on the 3D path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .config import PlannerConfig
from .sim import Trajectory

Paths = tuple[Path, Path]

DETOUR_COLOR = "tab:orange"
#: Obstacles are drawn at this many instants of the run on the 3D path.
OBSTACLE_INSTANTS = 3


def _figure(rows: int = 1, height: float = 3.6) -> tuple[Figure, list]:
    """A figure with ``rows`` stacked axes sharing the time axis."""
    fig = Figure(figsize=(8.0, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _save(fig: Figure, stem: str | Path) -> Paths:
    """Write ``stem.png`` and ``stem.svg`` (creating the folder) and return their paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    png, svg = stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".svg")
    fig.savefig(png, dpi=150)
    fig.savefig(svg)
    return png, svg


def _title(trajectory: Trajectory, what: str, label: str | None) -> str:
    return f"{what}: {trajectory.scenario} on {trajectory.robot}" + (f" ({label})" if label else "")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` of the consecutive true stretches of ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _shade_detour(ax, trajectory: Trajectory) -> None:
    """Shade the time spans of the detour (each row's command is held for ``dt``)."""
    t, dt = trajectory.t, trajectory.dt
    for k, (start, stop) in enumerate(_runs(trajectory.mode == "detour")):
        ax.axvspan(t[start], t[stop - 1] + dt, color=DETOUR_COLOR, alpha=0.2, lw=0, label="detour" if k == 0 else None)


def _time_axes(axes: list, trajectory: Trajectory, ylabels: list[str]) -> None:
    """Labels, grid, detour shading and legend of stacked time plots."""
    for ax, ylabel in zip(axes, ylabels):
        _shade_detour(ax, trajectory)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small", ncols=2)
    axes[-1].set_xlabel("time (s)")


def _thresholds(ax, config: PlannerConfig) -> None:
    """Horizontal lines at the distances that matter: d_safe (hard), d_s (buffer), d_f (field)."""
    for value, name, style in ((config.d_safe, "d_safe", ":"), (config.d_s, "d_s", "--"), (config.d_f, "d_f", "-.")):
        ax.axhline(value, color="0.3", ls=style, lw=1.0, label=f"{name} = {value:g} m")


def velocity_profile(trajectory: Trajectory, stem: str | Path, label: str | None = None) -> Paths:
    """End-effector Cartesian speed and velocity components (m/s) vs time (Figure 6b)."""
    fig, (ax,) = _figure()
    v = trajectory.ee_velocity
    for i, axis in enumerate("xyz"):
        ax.plot(trajectory.t, v[:, i], lw=0.9, label=f"v_{axis}")
    ax.plot(trajectory.t, np.linalg.norm(v, axis=1), color="k", lw=1.6, label="|v|")
    _time_axes([ax], trajectory, ["end-effector velocity (m/s)"])
    ax.set_title(_title(trajectory, "End-effector velocity", label))
    return _save(fig, stem)


def _per_joint(trajectory: Trajectory, values: np.ndarray, stem, what: str, ylabel: str, label: str | None) -> Paths:
    fig, (ax,) = _figure()
    for j in range(values.shape[1]):
        ax.plot(trajectory.t, values[:, j], lw=1.1, label=f"joint {j + 1}")
    _time_axes([ax], trajectory, [ylabel])
    ax.set_title(_title(trajectory, what, label))
    return _save(fig, stem)


def joint_velocities(trajectory: Trajectory, stem: str | Path, label: str | None = None) -> Paths:
    """Commanded joint velocities (rad/s) vs time (Figures 6c, 8, 9c)."""
    return _per_joint(trajectory, trajectory.dq, stem, "Joint velocities", "joint velocity (rad/s)", label)


def joint_angles(trajectory: Trajectory, stem: str | Path, label: str | None = None) -> Paths:
    """Joint angles (rad) vs time (Figures 7b-c, 9b)."""
    return _per_joint(trajectory, trajectory.q, stem, "Joint angles", "joint angle (rad)", label)


def _plot_distance(ax, trajectory: Trajectory, **style) -> None:
    d = np.where(np.isfinite(trajectory.min_distance), trajectory.min_distance, np.nan)
    ax.plot(trajectory.t, d, **style)


def distance(
    trajectory: Trajectory, stem: str | Path, config: PlannerConfig | None = None, label: str | None = None
) -> Paths:
    """Distance from the arm to the nearest obstacle (m) vs time, with d_safe, d_s and d_f
    (Figure 15c). ``config`` supplies the thresholds (default: :class:`PlannerConfig`'s)."""
    config = config if config is not None else PlannerConfig()
    fig, (ax,) = _figure()
    if np.any(np.isfinite(trajectory.min_distance)):
        _plot_distance(ax, trajectory, color="k", lw=1.4, label="min distance")
    else:
        ax.text(0.5, 0.5, "no obstacle", transform=ax.transAxes, ha="center", va="center")
    _thresholds(ax, config)
    _time_axes([ax], trajectory, ["distance to nearest obstacle (m)"])
    ax.set_title(_title(trajectory, "Arm-obstacle distance", label))
    return _save(fig, stem)


def _capsule_mesh(a: np.ndarray, b: np.ndarray, radius: float, n: int = 16) -> tuple[np.ndarray, ...]:
    """Surface grid (X, Y, Z) of a capsule: a sphere cut at its equator, the halves moved to
    ``b`` and ``a`` (a sphere when ``a == b``)."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    e3 = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(e3, [1.0, 0.0, 0.0] if abs(e3[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e3, e1)
    u = np.linspace(0.0, 2.0 * np.pi, n)
    v = np.concatenate((np.linspace(0.0, np.pi / 2, n // 2), np.linspace(np.pi / 2, np.pi, n // 2)))
    centre = np.where((np.arange(v.size) < n // 2)[:, None, None], b, a)  # first half-sphere at b
    su, cu, sv, cv = np.sin(u), np.cos(u), np.sin(v), np.cos(v)
    points = centre + radius * (
        np.outer(sv, cu)[..., None] * e1 + np.outer(sv, su)[..., None] * e2 + cv[:, None, None] * e3
    )
    return points[..., 0], points[..., 1], points[..., 2]


def _instants(trajectory: Trajectory) -> list[int]:
    """Rows at which to draw the obstacles: the closest approach, and rows spread evenly over
    the obstacles' motion (start, middle, end of it) unless the obstacles stand there where
    they do at a row already chosen (a static obstacle is drawn once)."""
    ends = np.concatenate((trajectory.obstacle_a, trajectory.obstacle_b), axis=1)  # (N, 2M, 3)
    step = np.linalg.norm(np.diff(ends, axis=0), axis=2).max(axis=1, initial=0.0)
    travelled = np.concatenate(([0.0], np.cumsum(step)))
    levels = np.linspace(0.0, travelled[-1], OBSTACLE_INSTANTS)
    candidates = [int(np.searchsorted(travelled, level - 1e-12)) for level in levels]
    if np.any(np.isfinite(trajectory.min_distance)):
        candidates.insert(0, int(np.argmin(trajectory.min_distance)))
    rows: list[int] = []
    for row in candidates:
        if not any(np.allclose(ends[row], ends[r], atol=1e-4) for r in rows):
            rows.append(row)
    return sorted(rows)


def path_3d(trajectory: Trajectory, stem: str | Path, label: str | None = None) -> Paths:
    """End-effector path in world (m), with the obstacles at a few instants (see
    :func:`_instants`; darker when later, the end effector's position then marked with the
    time) and the virtual targets (Figures 7a, 9a, 14)."""
    fig = Figure(figsize=(7.5, 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    ee, t = trajectory.ee, trajectory.t
    ax.plot(*ee.T, color="tab:blue", lw=1.6, label="end-effector path")
    for k, (start, stop) in enumerate(_runs(trajectory.mode == "detour")):
        segment = ee[max(start - 1, 0) : stop]
        ax.plot(*segment.T, color=DETOUR_COLOR, lw=2.4, label="detour" if k == 0 else None)
    ax.scatter(*ee[0], color="tab:green", s=40, label="start")
    ax.scatter(*trajectory.goal_position, color="tab:red", marker="*", s=90, label="goal")

    rows = _instants(trajectory) if trajectory.obstacle_radius.size else []
    for k, row in enumerate(rows):
        shade = str(0.75 - 0.5 * (k + 1) / len(rows))  # grey level: darker when later
        for a, b, r in zip(trajectory.obstacle_a[row], trajectory.obstacle_b[row], trajectory.obstacle_radius):
            ax.plot_surface(*_capsule_mesh(a, b, float(r)), color=shade, alpha=0.35, lw=0)
        ax.scatter(*ee[row], color="k", s=12)
        ax.text(*ee[row], f" t={t[row]:.1f} s", fontsize="x-small")
    if rows:
        times = ", ".join(f"{t[row]:.1f}" for row in rows)
        fig.text(0.01, 0.01, f"obstacles at t = {times} s (darker when later)", fontsize="small")

    targets = trajectory.virtual_target[np.all(np.isfinite(trajectory.virtual_target), axis=1)]
    if len(targets):
        ax.scatter(*np.unique(targets, axis=0).T, color="tab:purple", marker="x", s=30, label="virtual target")

    points = [ee, trajectory.goal_position[None], targets]
    if trajectory.obstacle_radius.size:
        points += [trajectory.obstacle_a[rows].reshape(-1, 3), trajectory.obstacle_b[rows].reshape(-1, 3)]
    cloud = np.concatenate(points)
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    half = 0.55 * float(np.max(high - low)) + 0.02
    mid = (low + high) / 2.0
    ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half), zlim=(mid[2] - half, mid[2] + half))
    ax.set_box_aspect((1.0, 1.0, 1.0))  # equal scale: a sphere looks round, distances read true
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(_title(trajectory, "End-effector path", label))
    return _save(fig, stem)


def comparison(
    trajectories: Mapping[str, Trajectory], stem: str | Path, config: PlannerConfig | None = None
) -> Paths:
    """Distance to the nearest obstacle (m, with d_safe, d_s, d_f) and end-effector speed
    (m/s) vs time of several runs, one colour per label."""
    config = config if config is not None else PlannerConfig()
    fig, (ax_d, ax_v) = _figure(rows=2, height=3.2)
    for label, tr in trajectories.items():
        _plot_distance(ax_d, tr, lw=1.3, label=label)
        ax_v.plot(tr.t, np.linalg.norm(tr.ee_velocity, axis=1), lw=1.3, label=label)
    _thresholds(ax_d, config)
    labelled = [(ax_d, "distance to nearest obstacle (m)"), (ax_v, "end-effector speed (m/s)")]
    return _finish_overlay(fig, labelled, [ax_d, ax_v], trajectories, "Comparison", stem)


def _finish_overlay(fig: Figure, labelled: list, legends: list, trajectories: Mapping[str, Trajectory], what: str, stem) -> Paths:
    """Y labels and grid of stacked overlay plots (``labelled``: (axes, label) pairs, top
    first), legends on ``legends``, the time label, a title naming the first run; saved."""
    for ax, ylabel in labelled:
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in legends:
        ax.legend(loc="best", fontsize="small")
    labelled[-1][0].set_xlabel("time (s)")
    first = next(iter(trajectories.values()))
    labelled[0][0].set_title(f"{what}: {first.scenario} on {first.robot}")
    return _save(fig, stem)


def field_comparison(
    trajectories: Mapping[str, Trajectory], stem: str | Path, config: PlannerConfig | None = None
) -> Paths:
    """Figure 9 as time series, several runs overlaid (one colour per label): the distance to
    the nearest obstacle (m, with d_safe, d_s, d_f), when the repulsion acts (one band per run:
    each re-entry into the field is a new band; a black bar marks the detour), and the joint speed ``|dq|`` (rad/s, log
    scale, so that a pseudo-inverse's singular kick shows beside a smooth run)."""
    config = config if config is not None else PlannerConfig()
    fig, (ax_d, ax_r, ax_q) = _figure(rows=3, height=2.8)
    labels = list(trajectories)
    for k, (label, tr) in enumerate(trajectories.items()):
        color = f"C{k}"
        _plot_distance(ax_d, tr, lw=1.3, color=color, label=label)
        level = len(labels) - 1 - k  # first run on top
        ax_r.fill_between(tr.t, level + 0.1, level + 0.9, where=tr.repulsion_active.astype(bool), step="post",
                          color=color, lw=0)
        for start, stop in _runs(tr.mode == "detour"):
            ax_r.plot([tr.t[start], tr.t[stop - 1] + tr.dt], [level + 0.5] * 2, color="k", lw=2.5)
        ax_q.semilogy(tr.t, np.maximum(np.linalg.norm(tr.dq, axis=1), 1e-4), lw=1.1, color=color, label=label)
    _thresholds(ax_d, config)
    ax_r.set_yticks(np.arange(len(labels)) + 0.5, labels[::-1], fontsize="small")
    ax_r.set_ylim(0.0, len(labels))
    labelled = [(ax_d, "distance to nearest obstacle (m)"), (ax_r, "repulsion acting"), (ax_q, "|dq| (rad/s)")]
    return _finish_overlay(fig, labelled, [ax_d], trajectories, "Field entries and joint speed (black bar: detour)", stem)


def figures(
    trajectory: Trajectory,
    directory: str | Path,
    prefix: str = "",
    config: PlannerConfig | None = None,
    label: str | None = None,
) -> list[Path]:
    """All five single-run figures as ``directory/<prefix><figure>.png|.svg``; their paths."""
    directory = Path(directory)
    paths: list[Path] = []
    for name, plot in (
        ("velocity_profile", velocity_profile),
        ("joint_velocities", joint_velocities),
        ("joint_angles", joint_angles),
        ("path_3d", path_3d),
    ):
        paths += plot(trajectory, directory / f"{prefix}{name}", label=label)
    paths += distance(trajectory, directory / f"{prefix}distance", config=config, label=label)
    return paths
