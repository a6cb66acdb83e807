"""Escape look-ahead: can the arm still get clear of where the obstacles are going?

The QP looks one step ahead: its distance rows bound each pair's closing speed by what the arm
can still cancel *along that pair's normal*. Against a hand that keeps reaching along the line
to the arm, a retreat along that line is caught (the hand is faster), while the escape moves
the arm sideways out of the line first (safety suite, jaco2 289 in docs/safety_results.md). No
per-step rule finds that: it needs a horizon.

This module gives one. It is off by default: ``PlannerConfig(escape_horizon=ESCAPE_HORIZON)``
turns it on. On the safety suite it saves breaches where they happen and makes a few where the
arm had kept clear; over the whole run the two cannot be told apart, with the least-travel
escape or the widest up to ``escape_clearance``, and it costs arrivals (docs/safety_results.md).

Each step, the planner's QP answer is *checked*: held for a step and then braked to rest as
hard as the limits allow, does the arm keep ``d_safe`` from every obstacle moving at its
present velocity over the horizon? If it does, the answer stands (braking is always there to
fall back on, and the next step checks again). If it does not, a sampled search looks for a
command sequence that does (:class:`EscapeSearch`), and the planner's QP then tracks that
sequence's next command under its hard rows and bounds.

The sequences are those of the safety suite's witness search: each joint moves its command
towards a target velocity at its acceleration limit until a switch time, then brakes to rest.
Every sequence keeps the velocity and acceleration limits by construction; a position limit
ends it as a failure. The roll-outs move the link capsules exactly (products of exponentials of
the joint twists at ``q``, :class:`ChainMotion`), not by a linearisation, and run compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .distance import segment_distance
from .errors import ConfigError
from .geometry import ObstacleSet


def require_serial_chain(robot) -> None:
    """Raise :class:`ConfigError` unless every capsule of ``robot`` moves with exactly the
    joints 0..l of its link l: what :class:`ChainMotion`'s products of exponentials assume."""
    _, _, support = robot.point_jacobian_tables()
    link = np.asarray(robot.capsule_link)
    if not np.array_equal(support > 0, np.arange(robot.nv)[None, :] <= link[:, None]):
        raise ConfigError(
            f"{robot.name}: the escape look-ahead needs a serial chain (each capsule moved by the joints up to its "
            "link's); PlannerConfig(escape_horizon=0) turns it off"
        )


@dataclass(frozen=True)
class ChainMotion:
    """A serial arm at ``q`` as what the roll-outs move.

    ``axes``, ``origins`` (nv, 3): each joint's unit axis and a point on it (world, m) at ``q``;
    ``prismatic`` (nv,) bool (a prismatic joint's axis is its direction of travel);
    ``ends`` (2K, 3): the capsule axis end points at ``q`` (m), A's then B's; ``capsule_joint``
    (K,): the last joint that moves each capsule; ``radius`` (K,) m. By the product of
    exponentials, the configuration ``q + delta`` moves a point of link l by
    ``exp(xi_0 delta_0) ... exp(xi_l delta_l)``, xi_j joint j's twist at ``q``.
    """

    axes: np.ndarray
    origins: np.ndarray
    prismatic: np.ndarray
    ends: np.ndarray
    capsule_joint: np.ndarray
    radius: np.ndarray

    @classmethod
    def of(cls, robot, check: bool = True) -> ChainMotion:
        """The arm as the last ``robot.update`` left it. Raises :class:`ConfigError` unless every
        capsule moves with the joints 0..l of a serial chain; ``check=False`` skips that, for a
        caller that made the check once (the planner, which builds one every step)."""
        if check:
            require_serial_chain(robot)
        nv = robot.nv
        axes, origins, prismatic = np.empty((nv, 3)), np.empty((nv, 3)), np.empty(nv, dtype=np.bool_)
        _joint_axes(robot.joint_jacobians(), axes, origins, prismatic)
        A, B, radius = robot.capsule_segments()
        return cls(axes, origins, prismatic, np.concatenate((A, B)), np.asarray(robot.capsule_link, dtype=np.intp),
                   np.array(radius, dtype=float))

    def ends_at(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The capsule axes' end points A, B (K, 3) m at ``q + delta`` (``delta`` (nv,) rad)."""
        nv, k = len(self.axes), len(self.radius)
        points = np.empty((2 * k, 3))
        _move_ends(self.axes, self.origins, self.prismatic, self.ends, self.capsule_joint, np.asarray(delta, dtype=float),
                   np.empty((nv, 3, 3)), np.empty((nv, 3)), np.empty((3, 3)), np.empty(3), points)
        return points[:k], points[k:]


@dataclass(frozen=True)
class Sequences:
    """A family of command sequences (:func:`rollouts`): from ``start`` (N, nv) rad/s, each
    joint moves its command towards ``target`` (N, nv) rad/s by at most its acceleration limit
    times the period, until ``switch`` (N, nv) s, then towards 0."""

    start: np.ndarray
    target: np.ndarray
    switch: np.ndarray

    def commands(self, steps: int, ddq_max: np.ndarray, dt: float) -> np.ndarray:
        """(N, steps, nv) the commands (rad/s) of every sequence over ``steps`` ticks of ``dt`` s,
        each changing by at most ``ddq_max dt`` a tick (``ddq_max`` (nv,) rad/s^2): the rule
        :func:`rollouts` plays at its own period, for a caller that sends or replays them."""
        step = ddq_max * dt
        u = np.broadcast_to(np.asarray(self.start, dtype=float), self.target.shape).copy()
        out = np.empty((self.target.shape[0], steps, self.target.shape[1]))
        for i in range(steps):
            u = np.clip(np.where(i * dt < self.switch, self.target, 0.0), u - step, u + step)
            out[:, i] = u
        return out


def rollouts(chain: ChainMotion, q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, sequences: Sequences,
             ddq_max: np.ndarray, period: float, ticks: int, obstacles: ObstacleSet, d_safe: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Play each sequence for ``ticks`` periods of ``period`` s from ``q`` against the obstacles
    moving at their present velocities. A sequence stops at its first failing tick: a pair
    closer than ``d_safe`` or a joint past its position limit.

    Returns, per sequence (N,): the ticks kept, from the first on (it escapes when it keeps all
    ``ticks``); the least pair distance less ``d_safe`` over the ticks played (m, -inf past a
    position limit); the joint travel, the norm of its offset from ``q`` at the last tick played
    (rad)."""
    n = sequences.target.shape[0]
    lasted, margin, travel = np.zeros(n, dtype=np.int64), np.full(n, np.inf), np.zeros(n)
    _rollouts(q, q_lower, q_upper, sequences.start, sequences.target, sequences.switch, ddq_max * period, period, ticks,
              chain.axes, chain.origins, chain.prismatic, chain.ends, chain.capsule_joint, chain.radius,
              obstacles.a, obstacles.b, obstacles.velocity_a, obstacles.velocity_b, obstacles.radius, d_safe, lasted, margin, travel)
    return lasted, margin, travel


@numba.njit(cache=True, nogil=True)
def _rollouts(q, q_lower, q_upper, start, target, switch, step, period, ticks, axes, origins, prismatic, ends, capsule_joint,
              radius, oa, ob, va, vb, obstacle_radius, d_safe, lasted, margin, travel) -> None:
    n_seq, nv = target.shape
    k_caps, m_obs = radius.shape[0], obstacle_radius.shape[0]
    u, offset = np.empty(nv), np.empty(nv)
    rot, trans = np.empty((nv, 3, 3)), np.empty((nv, 3))  # joint j's cumulative motion exp(xi_0 d_0)...exp(xi_j d_j)
    e_rot, e_trans = np.empty((3, 3)), np.empty(3)
    points = np.empty((2 * k_caps, 3))
    pa, pb = np.empty((m_obs, 3)), np.empty((m_obs, 3))
    for n in range(n_seq):
        u[:] = start[n]
        offset[:] = 0.0
        for tick in range(1, ticks + 1):
            within = True
            for j in range(nv):
                goal = target[n, j] if (tick - 1) * period < switch[n, j] else 0.0
                u[j] = min(max(goal, u[j] - step[j]), u[j] + step[j])
                offset[j] += u[j] * period
                if not q_lower[j] <= q[j] + offset[j] <= q_upper[j]:
                    within = False
            if not within:
                margin[n] = -np.inf
                break
            _move_ends(axes, origins, prismatic, ends, capsule_joint, offset, rot, trans, e_rot, e_trans, points)
            time = tick * period
            for m in range(m_obs):
                for r in range(3):
                    pa[m, r] = oa[m, r] + va[m, r] * time
                    pb[m, r] = ob[m, r] + vb[m, r] * time
            gap = np.inf
            for k in range(k_caps):
                for m in range(m_obs):
                    d = segment_distance(points[k], points[k + k_caps], pa[m], pb[m]) - radius[k] - obstacle_radius[m] - d_safe
                    gap = min(gap, d)
            margin[n] = min(margin[n], gap)
            if gap < 0.0:
                break
            lasted[n] += 1
        travel[n] = math.sqrt(np.sum(offset * offset))


@numba.njit(cache=True, nogil=True)
def _joint_axes(twists, axes, origins, prismatic) -> None:
    """Each joint's unit axis, a point on it (m) and whether it is prismatic, from its unit
    twist (v, w), the column of ``twists`` (6, nv) (WORLD frame). A revolute joint's twist has
    v = -w x c for any point c on its axis, so c = w x v / |w|^2; a prismatic joint's axis is v."""
    for j in range(twists.shape[1]):
        vx, vy, vz = twists[0, j], twists[1, j], twists[2, j]
        wx, wy, wz = twists[3, j], twists[4, j], twists[5, j]
        spin = math.sqrt(wx * wx + wy * wy + wz * wz)
        prismatic[j] = spin < 1e-9
        if prismatic[j]:
            axes[j, 0], axes[j, 1], axes[j, 2] = vx, vy, vz
            origins[j, 0], origins[j, 1], origins[j, 2] = 0.0, 0.0, 0.0
        else:
            axes[j, 0], axes[j, 1], axes[j, 2] = wx / spin, wy / spin, wz / spin
            spin2 = spin * spin
            origins[j, 0] = (wy * vz - wz * vy) / spin2
            origins[j, 1] = (wz * vx - wx * vz) / spin2
            origins[j, 2] = (wx * vy - wy * vx) / spin2


@numba.njit(cache=True, nogil=True)
def _move_ends(axes, origins, prismatic, ends, capsule_joint, offset, rot, trans, e_rot, e_trans, points) -> None:
    """``points`` (2K, 3) = the capsule ends after the joint offsets ``offset`` (nv,), with
    ``rot``, ``trans`` (nv, 3, 3), (nv, 3) and ``e_rot``, ``e_trans`` as workspace."""
    nv, k_caps = offset.shape[0], capsule_joint.shape[0]
    for j in range(nv):
        _joint_motion(axes[j], origins[j], prismatic[j], offset[j], e_rot, e_trans)
        if j == 0:
            rot[0], trans[0] = e_rot, e_trans
        else:  # (R, t) o (E, e) = (R E, R e + t)
            for r in range(3):
                for c in range(3):
                    rot[j, r, c] = rot[j - 1, r, 0] * e_rot[0, c] + rot[j - 1, r, 1] * e_rot[1, c] + rot[j - 1, r, 2] * e_rot[2, c]
                trans[j, r] = rot[j - 1, r, 0] * e_trans[0] + rot[j - 1, r, 1] * e_trans[1] + rot[j - 1, r, 2] * e_trans[2] + trans[j - 1, r]
    for p in range(2 * k_caps):
        j = capsule_joint[p % k_caps]
        for r in range(3):
            points[p, r] = rot[j, r, 0] * ends[p, 0] + rot[j, r, 1] * ends[p, 1] + rot[j, r, 2] * ends[p, 2] + trans[j, r]


@numba.njit(cache=True, nogil=True)
def _joint_motion(axis, origin, prismatic, angle, rot, trans) -> None:
    """(rot, trans) = exp(xi angle): a rotation by ``angle`` about the line through ``origin``
    along ``axis`` (Rodrigues), or a translation by ``angle`` along it for a prismatic joint."""
    if prismatic:
        for r in range(3):
            for c in range(3):
                rot[r, c] = 1.0 if r == c else 0.0
            trans[r] = axis[r] * angle
        return
    s, c1 = math.sin(angle), 1.0 - math.cos(angle)
    x, y, z = axis[0], axis[1], axis[2]
    rot[0, 0], rot[0, 1], rot[0, 2] = 1.0 - c1 * (y * y + z * z), c1 * x * y - s * z, c1 * x * z + s * y
    rot[1, 0], rot[1, 1], rot[1, 2] = c1 * x * y + s * z, 1.0 - c1 * (x * x + z * z), c1 * y * z - s * x
    rot[2, 0], rot[2, 1], rot[2, 2] = c1 * x * z - s * y, c1 * y * z + s * x, 1.0 - c1 * (x * x + y * y)
    for r in range(3):  # about the line through the origin: p -> R (p - o) + o
        trans[r] = origin[r] - (rot[r, 0] * origin[0] + rot[r, 1] * origin[1] + rot[r, 2] * origin[2])


def score(lasted: np.ndarray, margin: np.ndarray, travel: np.ndarray, ticks: int, clearance: float = 0.0) -> np.ndarray:
    """Ranks roll-outs of ``ticks`` ticks. An escape (all ticks kept) outranks every other.
    Among escapes, one whose ``margin`` (m) reaches ``clearance`` (m) outranks one that does
    not, and the least joint ``travel`` (rad) ranks first among those: the arm gives way no more
    than the prediction asks, so the task resumes sooner. Escapes short of the clearance rank by
    their margin: the prediction lags a reach that speeds up, and the wider escape is the one
    that survives it. The others rank by the ticks kept, then by the larger margin. ``tanh / 4``
    lies in [-1/4, 1/4] (it saturates in floating point), so a tick always outweighs any
    margin; with ``clearance`` 0 every escape reaches it."""
    escaped = lasted == ticks
    clear = ticks + 0.5 - 0.25 * np.tanh(travel)  # in (ticks + 1/4, ticks + 1/2]
    if clearance > 0.0:  # short of it: in [ticks, ticks + 1/4)
        clear = np.where(margin >= clearance, clear, ticks + 0.25 * np.maximum(margin, 0.0) / clearance)
    return np.where(escaped, clear, lasted + 0.25 * np.tanh(np.maximum(margin, -1e6)))


@dataclass(frozen=True)
class EscapePlan:
    """What :meth:`EscapeSearch.plan` found: ``command`` (nv,) rad/s, its sequence's next
    command (within the acceleration and velocity limits); ``escapes`` whether that sequence
    keeps ``d_safe`` over the whole horizon (else it is the one that lasts longest, then
    breaches least); ``margin`` its least predicted distance less ``d_safe`` (m);
    ``committed`` whether it is the last escape found, kept to (``commit``) when the search
    found none (``escapes`` is then whether it still escapes, ``margin`` its margin now)."""

    command: np.ndarray
    escapes: bool
    margin: float
    committed: bool = False


class EscapeSearch:
    """The escape look-ahead of one planner (see the module's docstring).

    ``horizon`` s, ``period`` s (the roll-outs' tick), ``samples`` sequences per round and
    ``rounds`` (a cross-entropy search: random targets first, then rounds drawn around the best
    eighth); ``dq_max``, ``ddq_max`` (nv,) the joint velocity and acceleration limits (rad/s,
    rad/s^2). Holds its random generator (seeded, restarted by :meth:`reset`, so a run is
    reproducible) and the last plan, which seeds the next step's search. With ``commit`` > 0 s,
    a step whose search finds no escape keeps to the last escape found, played on from where
    the arm is, for up to ``commit`` s after it was found. With ``clearance`` > 0 m, the search
    prefers escapes whose predicted margin reaches it (:func:`score`) and goes on searching,
    up to ``rounds``, until it finds one (the planner passes ``PlannerConfig.escape_clearance``;
    0 here is the plain least-travel ranking).
    """

    def __init__(self, robot, *, horizon: float, period: float, samples: int, rounds: int, dq_max: np.ndarray,
                 ddq_max: np.ndarray, d_safe: float, seed: int = 0, commit: float = 0.0, clearance: float = 0.0) -> None:
        self.robot = robot
        self.ticks = max(int(math.ceil(horizon / period - 1e-9)), 1)
        self.period, self.samples, self.rounds, self.d_safe, self.seed = period, samples, rounds, d_safe, seed
        self.commit, self.clearance = commit, clearance
        self.dq_max, self.ddq_max = np.asarray(dq_max, dtype=float), np.asarray(ddq_max, dtype=float)
        self.reset()

    @classmethod
    def of(cls, robot, config) -> EscapeSearch:
        """The search a :class:`~vpf_qp.config.PlannerConfig` ``config`` asks for (its
        ``escape_*`` settings, ``d_safe`` and its acceleration limits), for ``robot`` at its
        velocity limits: the planner's own, and what a benchmark that times it must build."""
        return cls(robot, horizon=config.escape_horizon, period=config.escape_period, samples=config.escape_samples,
                   rounds=config.escape_rounds, dq_max=robot.dq_max, ddq_max=config.ddq_limits(robot.nv),
                   d_safe=config.d_safe, commit=config.escape_commit, clearance=config.escape_clearance)

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (target, switch) of the last plan
        # (target, switch, time left in s) of the last escape found, switches counted from now
        self._committed: tuple[np.ndarray, np.ndarray, float] | None = None

    def release(self) -> None:
        """Forget the last escape found: a step that does not consult the look-ahead."""
        self._committed = None

    def _play(self, chain: ChainMotion, q: np.ndarray, sequences: Sequences, obstacles: ObstacleSet):
        return rollouts(chain, q, self.robot.q_lower, self.robot.q_upper, sequences, self.ddq_max, self.period, self.ticks,
                        obstacles, self.d_safe)

    def check(self, chain: ChainMotion, q: np.ndarray, dq: np.ndarray, obstacles: ObstacleSet) -> float:
        """The :func:`score` of the command ``dq`` (rad/s) held and then braked to rest as hard
        as the limits allow; it keeps ``d_safe`` over the horizon when above :attr:`ticks`.
        A clear check forgets the last plan (and any escape kept to): the next escape starts
        afresh."""
        nv = self.robot.nv
        brake = Sequences(dq[None, :], np.zeros((1, nv)), np.zeros((1, nv)))
        lasted, margin, travel = self._play(chain, q, brake, obstacles)
        if lasted[0] == self.ticks:
            self._last = self._committed = None
        return float(score(lasted, margin, travel, self.ticks, self.clearance)[0])

    def plan(self, chain: ChainMotion, q: np.ndarray, dq_prev: np.ndarray, dt: float, obstacles: ObstacleSet,
             incumbent: float = -np.inf) -> EscapePlan | None:
        """Search for the best sequence by :func:`score` from the last command ``dq_prev``
        (rad/s) for the arm at ``q`` (rad): an escape (the widest up to the clearance, then the
        least joint travel), else the one that keeps the arm clear longest, then with the
        largest margin. None when none scores above ``incumbent`` (the :meth:`check` of the
        command it would replace). The last plan, shifted by the step ``dt`` (s), competes in
        the first round; the search stops at the first round that finds an escape whose margin
        reaches the clearance."""
        rng, nv, samples, horizon = self._rng, self.robot.nv, self.samples, self.ticks * self.period
        dq_max = self.dq_max
        full = rng.choice((-1.0, 0.0, 1.0), (samples, nv), p=(0.4, 0.2, 0.4)) * dq_max
        target = np.where(rng.random((samples, nv)) < 0.3, rng.uniform(-1.0, 1.0, (samples, nv)) * dq_max, full)
        switch = rng.uniform(0.0, horizon, (samples, nv))
        if self._last is not None:
            target[0], switch[0] = self._last[0], np.maximum(self._last[1] - dt, 0.0)
        start = np.broadcast_to(dq_prev, (samples, nv))
        best, best_target, best_switch, best_lasted, best_margin = incumbent, None, None, 0, -np.inf
        for round_ in range(self.rounds):
            lasted, margin, travel = self._play(chain, q, Sequences(start, target, switch), obstacles)
            ranks = score(lasted, margin, travel, self.ticks, self.clearance)
            i = int(np.argmax(ranks))
            if ranks[i] > best:
                best, best_target, best_switch = ranks[i], target[i].copy(), switch[i].copy()
                best_lasted, best_margin = int(lasted[i]), float(margin[i])
            if (best_lasted == self.ticks and best_margin >= self.clearance) or round_ == self.rounds - 1:
                break
            elite = np.argsort(ranks)[-max(samples // 8, 2):]
            target = np.clip(rng.normal(target[elite].mean(0), target[elite].std(0) + 0.05 * dq_max, (samples, nv)), -dq_max, dq_max)
            switch = np.clip(rng.normal(switch[elite].mean(0), switch[elite].std(0) + self.period, (samples, nv)), 0.0, horizon)
        if self._committed is not None:  # one step older
            kept_target, kept_switch, left = self._committed
            self._committed = (kept_target, np.maximum(kept_switch - dt, 0.0), left - dt) if left > dt else None
        if best_lasted == self.ticks and self.commit > 0.0:
            self._committed = (best_target, best_switch, self.commit)
        elif best_lasted < self.ticks and self._committed is not None:
            return self._keep_committed(chain, q, dq_prev, dt, obstacles)
        if best_target is None:
            return None
        self._last = (best_target, best_switch)
        chosen = Sequences(dq_prev[None, :], best_target[None, :], best_switch[None, :])
        return EscapePlan(chosen.commands(1, self.ddq_max, dt)[0, 0], best_lasted == self.ticks, best_margin)

    def _keep_committed(self, chain: ChainMotion, q: np.ndarray, dq_prev: np.ndarray, dt: float,
                        obstacles: ObstacleSet) -> EscapePlan:
        """The last escape found, played on from ``q`` after ``dq_prev``: the prediction that
        no longer lets any sequence escape (a tracked hand that speeds up) came after the one
        the escape was made for, and giving the escape up for the fields' answer mid-retreat
        loses the ground it gained. Its margin is the one it has under the new prediction."""
        target, switch, _ = self._committed
        kept = Sequences(dq_prev[None, :], target[None, :], switch[None, :])
        lasted, margin, _ = self._play(chain, q, kept, obstacles)
        return EscapePlan(kept.commands(1, self.ddq_max, dt)[0, 0], bool(lasted[0] == self.ticks), float(margin[0]),
                          committed=True)
