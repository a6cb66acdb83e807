"""Skeleton tracking: a Kinect-style arm stream filtered into a :class:`~vpf_qp.geometry.HumanArm`.

A skeleton tracker (Kinect v2 and its kind) reports the joints ``shoulder``, ``elbow``,
``wrist``, ``hand`` (palm centre) and optionally ``hand_tip`` (finger tips) about 30 times a
second, with 1-2 cm of noise, dropped frames and 50-100 ms of latency. :class:`SkeletonTracker`
runs constant-velocity Kalman filters per joint on the frames' *capture* times (by default an
interacting multiple model of a steady and a manoeuvring person) and predicts the arm to the
planner's clock, so the latency is compensated and the planner's dampers get filtered joint
velocities. :class:`SkeletonStream` is a seeded simulator of such a stream for
tests and Monte Carlo runs.

Positions are in the world frame (the robot base frame, z up) in metres, velocities in m/s,
times in seconds on one clock shared by the sensor's capture stamps and the planner (the
caller converts the sensor's clock once). See docs/safety.md for the filter equations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError, InputError
from .geometry import ARM_JOINTS, MAX_ARM_RADIUS, MAX_ARM_SEGMENT, MAX_POSITION, MAX_SPEED, HumanArm, _arm_radii
from .validation import as_point, as_positive, as_time

#: Joints a frame may carry, in state order; the first four are required in every frame.
TRACKED_JOINTS = ARM_JOINTS + ("hand_tip",)
_TIP = len(ARM_JOINTS)
#: Consecutive joints whose distance is a body segment (hand-to-tip included), for the frame check.
_SEGMENTS = tuple(zip(TRACKED_JOINTS[:-1], TRACKED_JOINTS[1:]))
#: Least probability of a model after a frame (IMM): no evidence makes a model impossible.
_MODE_FLOOR = 1e-9


def _positive(owner: str, name: str, value, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{owner}.{name}: expected a finite number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ConfigError(f"{owner}.{name}: expected a number {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of :class:`SkeletonTracker` (frozen, validated: :class:`ConfigError`).

    * ``timeout`` (s, 0.2) -- the tracker is stale when the newest frame was *captured* longer
      ago than this. The age includes the sensor latency (50-100 ms), so 0.2 s tolerates about
      3 consecutive lost frames at 30 Hz before the planner must stop.
    * ``max_prediction`` (s, 0.2) -- cap on the constant-velocity prediction horizon: beyond it
      the arm is held at the position predicted that far ahead (constant-velocity extrapolation
      of a hand accelerating at 10 m/s^2 errs by 5 cm after 0.1 s and 20 cm after 0.2 s).
    * ``measurement_noise`` (m, 0.015) -- standard deviation of each coordinate of a joint
      measurement: the 1-2 cm jitter of a Kinect v2 skeleton at 1-3 m.
    * ``acceleration_noise`` (m^2/s^3, 0.05) -- spectral density q of the white-noise
      acceleration driving each coordinate (the velocity random walk grows as sqrt(q dt)); with
      ``manoeuvre_noise``, the q of the *steady* model. 0.05 stills a standing person's tracked
      velocity to about 0.08 m/s (0.2 m/s with q = 1, 0.5 m/s with q = 10), so that the
      planner's yield term no longer reacts to the jitter; the margin the jitter gave is the
      planner's ``yield_uncertainty`` now (docs/safety.md). Alone (``manoeuvre_noise=None``),
      1.0 was the tuned value: the smallest error of the arm predicted over the latency for a
      0.4 s reach peaking at 2.3 m/s on :class:`SkeletonStream`.
    * ``manoeuvre_noise`` (m^2/s^3, 30.0) -- the q of a second, *manoeuvre* model: the filter is
      an interacting multiple model (IMM) of a steady person (``acceleration_noise``) and one
      who starts or stops a reach (this q), mixed by their probabilities every frame. The
      steady model keeps a standing person's jitter as low as one filter of its q would, and the
      manoeuvre model takes over within a few frames of a hand accelerating: a fast reach is
      picked up 40 ms sooner than by one filter of q = 1, a slow one 70 ms later
      (``benchmarks/tracker.py``, docs/safety.md). None: one constant-velocity filter of
      ``acceleration_noise``.
    * ``manoeuvre_rate``, ``settle_rate`` (1/s, 1.0 and 2.0) -- rates of the Markov chain between
      the models: steady -> manoeuvre and back. 1/rate is the mean time in a mode (a reach lasts
      about 0.5 s); the transition probabilities over a frame interval dt are the chain's exact
      ones, so dropped frames only lengthen the interval.
    * ``initial_speed`` (m/s, 2.0) -- standard deviation of the velocity prior of a joint's first
      frame (its velocity is taken as 0): the 2 m/s hand speed of ISO 13855.
    * ``radii`` -- (upper arm, forearm, hand) capsule radii (m), or None for
      :attr:`HumanArm.DEFAULT_RADII`.
    """

    timeout: float = 0.2
    max_prediction: float = 0.2
    measurement_noise: float = 0.015
    acceleration_noise: float = 0.05
    initial_speed: float = 2.0
    radii: tuple[float, float, float] | None = None
    manoeuvre_noise: float | None = 30.0
    manoeuvre_rate: float = 1.0
    settle_rate: float = 2.0

    def __post_init__(self) -> None:
        for name in ("timeout", "max_prediction", "measurement_noise", "acceleration_noise", "initial_speed",
                     "manoeuvre_rate", "settle_rate"):
            _positive("TrackerConfig", name, getattr(self, name))
        if self.manoeuvre_noise is not None:
            _positive("TrackerConfig", "manoeuvre_noise", self.manoeuvre_noise)
        if self.radii is not None:
            radii = tuple(self.radii)
            if len(radii) != 3:
                raise ConfigError(f"TrackerConfig.radii: expected (upper_arm, forearm, hand), got {self.radii!r}")
            for r in radii:
                if _positive("TrackerConfig", "radii", r) > MAX_ARM_RADIUS:
                    raise ConfigError(f"TrackerConfig.radii: {r} m is above {MAX_ARM_RADIUS} m (a unit error?)")
            object.__setattr__(self, "radii", tuple(float(r) for r in radii))

    @property
    def process_noises(self) -> tuple[float, ...]:
        """The q (m^2/s^3) of each model, steady first: one without ``manoeuvre_noise``."""
        q = (self.acceleration_noise,)
        return q if self.manoeuvre_noise is None else q + (self.manoeuvre_noise,)


def _longest_segment_squared(joints: np.ndarray) -> float:
    """The squared length (m^2) of the longest segment between consecutive rows of ``joints``."""
    d = np.diff(joints, axis=0)
    return float(np.einsum("ij,ij->i", d, d).max())


class SkeletonTracker:
    """Per-joint constant-velocity Kalman filters over a skeleton stream, one model or an
    interacting multiple model (IMM) of a steady and a manoeuvring person.

    Each coordinate of each joint has the state (position, velocity) with the white-noise
    acceleration model, one per model (:attr:`TrackerConfig.process_noises`); the three
    coordinates of a joint share one 2x2 covariance (isotropic noise), so the state is
    ``(m, 5, 3)`` positions and velocities and ``(m, 5, 2, 2)`` covariances for ``m`` models.
    The model is the whole arm's (a person reaches with hand, wrist and elbow together), so its
    ``(m,)`` probabilities are updated by the likelihood of every measured joint at once. With
    one model this is the plain Kalman filter. All joints are kept at the capture time of the
    newest accepted frame; :meth:`arm` reads the estimate combined over the models.

    Frame order: a frame whose capture time is not later than the newest accepted one (a
    duplicate, or one overtaken in delivery) is ignored and counted in :attr:`ignored`: a
    Kalman filter cannot take a measurement from its past without re-running, and the newer
    frame already carries fresher information.
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config if config is not None else TrackerConfig()
        if not isinstance(self.config, TrackerConfig):
            raise InputError(f"config: expected a TrackerConfig, got {type(self.config).__name__}")
        self._r2 = self.config.measurement_noise**2
        self._q = np.array(self.config.process_noises)[:, None]  # (m, 1): broadcast over joints
        self._radii = _arm_radii(self.config.radii)  # (3,) m, frozen by the first arm: every arm shares it
        self.reset()

    def reset(self) -> None:
        """Forget every frame (a new person, or the tracker re-acquired)."""
        n, m = len(TRACKED_JOINTS), len(self._q)
        self._t: float | None = None  # capture time of the state (s)
        self._p = np.zeros((m, n, 3))
        self._v = np.zeros((m, n, 3))
        self._P = np.zeros((m, n, 2, 2))
        self._mode = self._stationary_modes()  # probability of each model
        self._position = np.zeros((n, 3))  # the estimate combined over the models
        self._velocity = np.zeros((n, 3))
        self._seen = np.zeros(n, dtype=bool)
        self._measured_at = np.full(n, -math.inf)  # capture time of each joint's last measurement
        self._measured = np.zeros((n, 3))  # each joint's newest measured position
        #: Frames ignored because they were not newer than the newest accepted one.
        self.ignored = 0
        #: Arms whose prediction was shortened to keep the segments valid (:meth:`arm`).
        self.shortened = 0

    @property
    def timestamp(self) -> float | None:
        """Capture time (s) of the newest accepted frame, None before the first."""
        return self._t

    @property
    def manoeuvre_probability(self) -> float:
        """Probability of the manoeuvre model at the newest frame (its prior before the first);
        0 without ``manoeuvre_noise``."""
        return float(self._mode[1]) if len(self._mode) > 1 else 0.0

    def update(self, timestamp: float, joints: Mapping[str, object]) -> bool:
        """Take one frame captured at ``timestamp`` (s); return whether it was used.

        ``joints`` maps ``"shoulder"``, ``"elbow"``, ``"wrist"``, ``"hand"`` (required) and
        optionally ``"hand_tip"`` to (3,) world positions (m). The whole frame is refused with
        :class:`InputError`, the state untouched, when the timestamp is not finite, a name is
        unknown or missing, a position is not a finite 3-vector, or a segment between
        consecutive joints is longer than :data:`~vpf_qp.geometry.MAX_ARM_SEGMENT` (a unit
        error or swapped joints). Returns False, and changes nothing, for a frame not newer than
        the newest accepted one.
        """
        t = as_time("timestamp", timestamp)
        if not isinstance(joints, Mapping):
            raise InputError(f"joints: expected a mapping of joint name to position, got {type(joints).__name__}")
        unknown = sorted(set(joints) - set(TRACKED_JOINTS))
        missing = [j for j in ARM_JOINTS if j not in joints]
        if unknown or missing:
            raise InputError(f"joints: unknown {unknown}, missing {missing}; expected {ARM_JOINTS} and optionally 'hand_tip'")
        z = {name: as_point(f"joints[{name!r}]", value) for name, value in joints.items()}
        for a, b in _SEGMENTS:
            if a in z and b in z:
                length = float(np.linalg.norm(z[b] - z[a]))
                if length > MAX_ARM_SEGMENT:
                    raise InputError(f"joints[{a!r}], joints[{b!r}]: {length:.3g} m apart, above {MAX_ARM_SEGMENT} m")
        if self._t is not None and t <= self._t:
            self.ignored += 1
            return False
        if self._t is not None:
            self._mix(t - self._t)
            self._predict(t - self._t)
        self._t = t
        has_tip = "hand_tip" in z
        measured = np.ones(len(TRACKED_JOINTS), dtype=bool)
        measured[_TIP] = has_tip
        Z = np.stack([z[j] for j in ARM_JOINTS] + ([z["hand_tip"]] if has_tip else [np.zeros(3)]))
        self._correct(Z, measured & self._seen)
        new = measured & ~self._seen
        self._p[:, new] = Z[new]
        self._v[:, new] = 0.0
        self._P[:, new] = np.diag([self._r2, self.config.initial_speed**2])
        self._seen |= measured
        self._measured_at[measured] = t
        self._measured[measured] = Z[measured]
        # The models' mean, as the steady model's estimate plus the weighted offsets of the others:
        # exact where they agree (a joint's first frame).
        self._position = self._p[0] + np.einsum("m,mnd->nd", self._mode[1:], self._p[1:] - self._p[0])
        self._velocity = self._v[0] + np.einsum("m,mnd->nd", self._mode[1:], self._v[1:] - self._v[0])
        return True

    def _transition(self, dt: float) -> np.ndarray:
        """(2, 2) probabilities of being in model j ``dt`` seconds after model i: the exact
        two-state Markov chain of ``manoeuvre_rate`` and ``settle_rate`` (two models only)."""
        up, down = self.config.manoeuvre_rate, self.config.settle_rate
        moved = -math.expm1(-(up + down) * dt) / (up + down)
        return np.array([[1.0 - up * moved, up * moved], [down * moved, 1.0 - down * moved]])

    def _stationary_modes(self) -> np.ndarray:
        """The chain's long-run model probabilities: the prior before the first frame."""
        if len(self._q) == 1:
            return np.ones(1)
        up, down = self.config.manoeuvre_rate, self.config.settle_rate
        return np.array([down, up]) / (up + down)

    def _mix(self, dt: float) -> None:
        """IMM interaction: each model restarts from the others' estimates weighted by the
        probability that the arm was in them, given that it is in this model now. The spread
        of the estimates joins the covariance, averaged over the coordinates to keep it
        isotropic. The identity for one model."""
        if len(self._q) == 1:
            return
        transition = self._transition(dt)
        predicted = self._mode @ transition  # (m,)
        weight = self._mode[:, None] * transition / predicted  # (from, to)
        p = np.einsum("ij,ind->jnd", weight, self._p)
        v = np.einsum("ij,ind->jnd", weight, self._v)
        dp = self._p[:, None] - p[None]  # (from, to, n, 3)
        dv = self._v[:, None] - v[None]
        cross = (dp * dv).mean(-1)
        spread = np.stack([(dp * dp).mean(-1), cross, cross, (dv * dv).mean(-1)], -1)
        spread = spread.reshape(*spread.shape[:-1], 2, 2)  # (from, to, n, 2, 2)
        self._P = np.einsum("ij,ijnab->jnab", weight, self._P[:, None] + spread)
        self._p, self._v, self._mode = p, v, predicted

    def _predict(self, dt: float) -> None:
        """Move every joint ``dt`` seconds ahead in every model: x = F x, P = F P F' + Q(dt)."""
        q = self._q
        self._p += self._v * dt
        P = self._P
        p00, p01, p11 = P[..., 0, 0], P[..., 0, 1], P[..., 1, 1]
        n00 = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt**3 / 3.0
        n01 = p01 + dt * p11 + q * dt * dt / 2.0
        n11 = p11 + q * dt
        P[..., 0, 0], P[..., 0, 1], P[..., 1, 0], P[..., 1, 1] = n00, n01, n01, n11

    def _correct(self, Z: np.ndarray, rows: np.ndarray) -> None:
        """Kalman update of the joints ``rows`` (bool mask) with position measurements ``Z``
        (H = [1 0]) in every model, and Bayes' rule on the model probabilities with each
        model's innovation likelihood over the measured joints. Computed on every joint with the
        other joints' gain zeroed: cheaper than indexing tiny arrays."""
        P = self._P
        S = P[..., 0, 0] + self._r2  # (m, n) innovation variance per coordinate
        gain = P[..., :, 0] * (rows / S)[..., None]  # (m, n, 2): position, velocity
        innovation = Z - self._p
        self._p += gain[..., :1] * innovation
        self._v += gain[..., 1:] * innovation
        P -= gain[..., :, None] * P[..., 0, None, :]
        if len(self._q) > 1:
            log_likelihood = -0.5 * np.einsum("mnd,mnd->mn", innovation, innovation) / S - 1.5 * np.log(S)
            log_likelihood = log_likelihood @ rows  # (m,): Gaussian, up to a constant, over the measured joints
            posterior = self._mode * np.exp(log_likelihood - log_likelihood.max())
            # The floor keeps every model reachable by the mixing however one-sided the evidence.
            posterior = np.maximum(posterior / posterior.sum(), _MODE_FLOOR)
            self._mode = posterior / posterior.sum()

    def age(self, now: float) -> float:
        """Seconds since the capture of the newest accepted frame (inf before the first)."""
        now = as_time("now", now)
        return math.inf if self._t is None else now - self._t

    def is_stale(self, now: float) -> bool:
        """Whether no frame newer than ``timeout`` seconds has been accepted (True before the first)."""
        return self.age(now) > self.config.timeout

    def arm(self, now: float, *, predict: bool = True) -> HumanArm | None:
        """The tracked arm at time ``now`` (s), None before the first frame.

        With ``predict`` every joint is moved along its filtered velocity by the horizon
        ``clip(now - timestamp, 0, max_prediction)`` (the latency, plus the time since the
        frame arrived); without, the arm is the filtered state at the newest frame's capture
        time (what a separation bound built on the measured position needs, docs/safety.md).
        Positions and velocities are the models' estimates weighted by their probabilities.
        ``velocities`` are the filtered joint velocities (m/s), each capped at
        :data:`~vpf_qp.geometry.MAX_SPEED` (only a glitch reaches it). The hand capsule ends at
        ``hand_tip`` while the tip has been measured within ``timeout`` of the newest frame,
        otherwise at ``hand``. A stale tracker still answers, with the horizon capped.
        """
        now = as_time("now", now)
        if self._t is None:
            return None
        horizon = min(max(now - self._t, 0.0), self.config.max_prediction) if predict else 0.0
        end = _TIP if self._t - self._measured_at[_TIP] <= self.config.timeout else _TIP - 1
        rows = [0, 1, 2, end]
        v = self._velocity[rows]
        speed = np.sqrt(np.einsum("ij,ij->i", v, v))
        if speed.max() > MAX_SPEED:
            v = v * np.minimum(1.0, MAX_SPEED / np.maximum(speed, MAX_SPEED))[:, None]
        p = self._position[rows] + horizon * v
        if _longest_segment_squared(p) > MAX_ARM_SEGMENT**2:
            p = self._within_segments(rows, v, horizon)
        if np.abs(p).max() > MAX_POSITION:  # a person tracked 100 m away: the checked path names it
            return HumanArm(p[0], p[1], p[2], p[3], velocities=v, radii=self._radii)
        # Every other check HumanArm makes holds by construction: built every control step.
        return HumanArm._from_checked(p, v, self._radii)

    def _within_segments(self, rows: list[int], v: np.ndarray, horizon: float) -> np.ndarray:
        """The arm predicted over the longest horizon up to ``horizon`` that keeps every segment
        within :data:`~vpf_qp.geometry.MAX_ARM_SEGMENT`, or the newest frame's measured joints
        when not even the filtered state does. Joints extrapolated apart (an outlier frame read
        as a manoeuvre) would otherwise make an arm that :class:`HumanArm` refuses; counted in
        :attr:`shortened`."""
        self.shortened += 1
        p0 = self._position[rows]
        d, w = np.diff(p0, axis=0), np.diff(v, axis=0)
        a, b, c = np.einsum("ij,ij->i", w, w), 2.0 * np.einsum("ij,ij->i", d, w), np.einsum("ij,ij->i", d, d)
        c = c - MAX_ARM_SEGMENT**2
        if c.max() > 0.0:
            return self._measured[rows].copy()
        # |d + h w| = MAX at the positive root of a h^2 + b h + c (c <= 0); no root where a = 0.
        with np.errstate(divide="ignore", invalid="ignore"):
            roots = np.where(a > 0.0, (-b + np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a), np.inf)
        return p0 + min(horizon, float(roots.min())) * v


@dataclass(frozen=True)
class Frame:
    """One simulated skeleton frame: ``capture`` and ``delivery`` times (s) and the measured
    ``joints`` (name -> (3,) world position, m)."""

    capture: float
    delivery: float
    joints: dict[str, np.ndarray]


class SkeletonStream:
    """A seeded simulator of a skeleton stream, from true joint trajectories.

    ``trajectories`` maps each of ``"shoulder"``, ``"elbow"``, ``"wrist"``, ``"hand"`` (and
    optionally ``"hand_tip"``) to a callable ``t -> (3,)`` true world position (m). Frames are
    captured every ``1 / rate`` seconds; each joint coordinate gets Gaussian noise of standard
    deviation ``noise`` (m); frames are lost in bursts (a two-state Gilbert-Elliott chain whose
    long-run lost fraction is ``dropout`` and whose mean burst length is ``mean_burst`` frames, 1 for isolated single-frame losses);
    each kept frame is delivered ``latency`` seconds after capture, drawn uniformly from
    ``latency = (low, high)``. Independent latencies reorder deliveries when ``high - low``
    exceeds the frame period, as a loaded sensor pipeline does.

    Reproducible: :meth:`frames` draws from a generator seeded afresh with ``seed``, so its
    result depends only on the seed and its arguments.
    """

    def __init__(
        self,
        trajectories: Mapping[str, Callable[[float], object]],
        *,
        seed: int,
        rate: float = 30.0,
        noise: float = 0.015,
        dropout: float = 0.0,
        mean_burst: float = 1.0,
        latency: tuple[float, float] = (0.05, 0.1),
    ) -> None:
        unknown = sorted(set(trajectories) - set(TRACKED_JOINTS))
        missing = [j for j in ARM_JOINTS if j not in trajectories]
        if unknown or missing:
            raise InputError(f"trajectories: unknown {unknown}, missing {missing}")
        for name, f in trajectories.items():
            if not callable(f):
                raise InputError(f"trajectories[{name!r}]: expected a callable of time, got {type(f).__name__}")
            as_point(f"trajectories[{name!r}](0.0)", f(0.0))
        self.trajectories = dict(trajectories)
        self.seed = seed
        self.rate = as_positive("rate", rate)
        self.noise = as_positive("noise", noise, allow_zero=True)
        self.dropout = as_positive("dropout", dropout, allow_zero=True)
        if self.dropout >= 1.0:
            raise InputError(f"dropout: expected a lost fraction in [0, 1), got {dropout!r}")
        self.mean_burst = as_positive("mean_burst", mean_burst)
        if self.mean_burst < 1.0:
            raise InputError(f"mean_burst: expected a mean burst length >= 1 frame, got {mean_burst!r}")
        low, high = (as_positive("latency", x, allow_zero=True) for x in latency)
        if high < low:
            raise InputError(f"latency: expected (low, high) with low <= high, got {latency!r}")
        self.latency = (low, high)

    def truth(self, t: float) -> dict[str, np.ndarray]:
        """The true joint positions at time ``t`` (s)."""
        return {name: np.asarray(f(t), dtype=float) for name, f in self.trajectories.items()}

    def frames(self, start: float, stop: float) -> list[Frame]:
        """The frames captured in ``[start, stop)`` that are not lost, in delivery order."""
        rng = np.random.default_rng(self.seed)
        count = max(0, math.ceil((stop - start) * self.rate - 1e-9))
        leave = 1.0 / self.mean_burst
        # Entering a burst at this rate makes the chain's stationary lost fraction ``dropout``.
        enter = self.dropout * leave / (1.0 - self.dropout)
        lost = rng.random() < self.dropout  # start from the stationary distribution
        frames = []
        for k in range(count):
            if k:
                lost = rng.random() >= leave if lost else rng.random() < enter
            t = start + k / self.rate
            # Drawn for lost frames too, so the kept frames' noise does not depend on ``dropout``.
            noise = rng.normal(0.0, self.noise, (len(self.trajectories), 3))
            latency = rng.uniform(*self.latency)
            if lost:
                continue
            joints = {name: np.asarray(f(t), dtype=float) + e for (name, f), e in zip(self.trajectories.items(), noise)}
            frames.append(Frame(t, t + latency, joints))
        frames.sort(key=lambda f: f.delivery)
        return frames

