"""The skeleton tracker (per-joint Kalman filters, latency compensation, staleness) and the
seeded skeleton-stream simulator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vpf_qp.errors import ConfigError, InputError
from vpf_qp.geometry import MAX_SPEED, HumanArm
from vpf_qp.tracking import ARM_JOINTS, Frame, SkeletonStream, SkeletonTracker, TrackerConfig

SHOULDER = np.array([0.0, 0.6, 1.2])
ELBOW = np.array([0.0, 0.6, 0.9])
WRIST = np.array([0.25, 0.6, 0.9])
HAND = np.array([0.33, 0.6, 0.9])
TIP = np.array([0.42, 0.6, 0.9])
VELOCITY = np.array([0.5, -0.3, 0.2])  # 0.62 m/s, a brisk approach
NOISE = 0.015


def rigid(velocity=VELOCITY, tip: bool = False) -> dict:
    """True trajectories of an arm translating at constant ``velocity`` (m/s)."""
    points = {"shoulder": SHOULDER, "elbow": ELBOW, "wrist": WRIST, "hand": HAND}
    if tip:
        points["hand_tip"] = TIP
    return {name: (lambda t, p=p: p + velocity * t) for name, p in points.items()}


def frame(offset=np.zeros(3), **changes) -> dict:
    joints = {"shoulder": SHOULDER + offset, "elbow": ELBOW + offset, "wrist": WRIST + offset, "hand": HAND + offset}
    joints.update(changes)
    return joints


def rms(errors) -> float:
    return float(np.sqrt(np.mean(np.square(errors))))


# --- configuration ----------------------------------------------------------------------------


def test_config_defaults_frozen_and_validated():
    config = TrackerConfig()
    assert (config.timeout, config.measurement_noise) == (0.2, 0.015)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.timeout = 1.0
    for bad in ({"timeout": 0.0}, {"max_prediction": -0.1}, {"measurement_noise": math.nan},
                {"acceleration_noise": math.inf}, {"initial_speed": True}, {"timeout": "0.2"},
                {"radii": (0.05, 0.05)}, {"radii": (0.05, 0.05, 0.5)}, {"radii": (0.05, 0.0, 0.05)}):
        with pytest.raises(ConfigError):
            TrackerConfig(**bad)
    with pytest.raises(InputError):
        SkeletonTracker(config={"timeout": 0.2})


def test_radii_reach_the_arm():
    tracker = SkeletonTracker(TrackerConfig(radii=[0.08, 0.07, 0.06]))
    tracker.update(0.0, frame())
    assert tracker.arm(0.0).radii.tolist() == [0.08, 0.07, 0.06]


# --- the filter ---------------------------------------------------------------------------------


def test_before_the_first_frame():
    tracker = SkeletonTracker()
    assert tracker.arm(1.0) is None
    assert tracker.age(1.0) == math.inf and tracker.is_stale(1.0)
    assert tracker.timestamp is None


def test_filter_converges_on_a_constant_velocity_arm():
    # Dropped frames (20 %, bursts of 2) give the filter irregular intervals between updates.
    stream = SkeletonStream(rigid(), seed=3, noise=NOISE, dropout=0.2, mean_burst=2.0, latency=(0.1, 0.1))
    tracker = SkeletonTracker()
    position_error, raw_error, velocity_error = [], [], []
    for f in stream.frames(0.0, 6.0):
        assert tracker.update(f.capture, f.joints)
        if f.capture < 1.0:  # let the filter settle
            continue
        arm = tracker.arm(f.capture, predict=False)
        truth = stream.truth(f.capture)
        for name in ("shoulder", "elbow", "wrist", "hand"):
            position_error.append(getattr(arm, name) - truth[name])
            raw_error.append(f.joints[name] - truth[name])
        velocity_error.append(arm.velocities - VELOCITY)
    # Per coordinate: the filtered error is below the measurement noise and the raw error.
    assert rms(position_error) < 0.8 * NOISE
    assert rms(position_error) < 0.8 * rms(raw_error)
    assert rms(velocity_error) < 0.15  # m/s per coordinate, against 1.5 cm noise at 30 Hz
    assert np.all(np.abs(np.mean(velocity_error, axis=(0, 1))) < 0.02)  # and unbiased


def test_prediction_over_the_latency_beats_the_last_frame():
    stream = SkeletonStream(rigid(), seed=5, noise=NOISE, latency=(0.05, 0.1))
    tracker = SkeletonTracker()
    predicted, last_frame = [], []
    for f in stream.frames(0.0, 6.0):
        if not tracker.update(f.capture, f.joints) or f.capture < 1.0:
            continue
        now = f.delivery + 0.01  # the planner's next cycle after the frame arrived
        truth = stream.truth(now)["hand"]
        predicted.append(tracker.arm(now).hand - truth)
        last_frame.append(f.joints["hand"] - truth)
    assert rms(predicted) < 0.75 * rms(last_frame)


def test_update_accepts_irregular_intervals_exactly_like_the_kalman_equations():
    """One joint coordinate against a textbook Kalman filter with F, Q of the white-noise
    acceleration model, over uneven intervals."""
    config = TrackerConfig(manoeuvre_noise=None)
    tracker = SkeletonTracker(config)
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.01, 0.2, 15))
    r2, q = config.measurement_noise**2, config.acceleration_noise
    x, P, t_prev = None, None, None
    for t in times:
        offset = rng.normal(0.0, 0.05, 3)
        tracker.update(t, frame(offset))
        z = HAND[0] + offset[0]
        if x is None:
            x, P = np.array([z, 0.0]), np.diag([r2, config.initial_speed**2])
        else:
            dt = t - t_prev
            F = np.array([[1.0, dt], [0.0, 1.0]])
            Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
            x, P = F @ x, F @ P @ F.T + Q
            K = P[:, 0] / (P[0, 0] + r2)
            x, P = x + K * (z - x[0]), P - np.outer(K, P[0])
        t_prev = t
    arm = tracker.arm(times[-1], predict=False)
    assert arm.hand[0] == pytest.approx(x[0], abs=1e-12)
    assert arm.velocities[3, 0] == pytest.approx(x[1], abs=1e-9)


def test_dropout_prediction_keeps_going_then_is_capped_and_flagged_stale():
    config = TrackerConfig()
    tracker = SkeletonTracker(config)
    for k in range(60):  # 2 s of noiseless frames, then nothing
        t = k / 30.0
        tracker.update(t, frame(VELOCITY * t))
    last = 59 / 30.0
    v = tracker.arm(last).velocities[3]
    np.testing.assert_allclose(v, VELOCITY, atol=1e-3)
    for gap in (0.05, 0.15):  # extrapolated along the filtered velocity
        np.testing.assert_allclose(tracker.arm(last + gap).hand, HAND + VELOCITY * (last + gap), atol=1e-3)
        assert not tracker.is_stale(last + gap)
    assert tracker.age(last + 0.15) == pytest.approx(0.15)
    assert not tracker.is_stale(last + config.timeout)
    assert tracker.is_stale(last + config.timeout + 1e-6)
    capped = HAND + VELOCITY * (last + config.max_prediction)
    for late in (0.3, 5.0):  # stale: still an arm, held at the capped prediction
        arm = tracker.arm(last + late)
        np.testing.assert_allclose(arm.hand, capped, atol=1e-3)
        np.testing.assert_allclose(arm.velocities[3], v)
    # A clock behind the newest frame does not extrapolate backwards.
    np.testing.assert_allclose(tracker.arm(last - 0.1).hand, tracker.arm(last, predict=False).hand)
    # A frame after the gap makes it fresh again.
    assert tracker.update(last + 1.0, frame(VELOCITY * (last + 1.0)))
    assert not tracker.is_stale(last + 1.05)


def test_out_of_order_and_duplicate_frames_are_ignored():
    tracker = SkeletonTracker()
    assert tracker.update(1.0, frame())
    before = tracker.arm(1.0, predict=False)
    assert not tracker.update(0.9, frame(np.array([0.3, 0.0, 0.0])))  # overtaken in delivery
    assert not tracker.update(1.0, frame(np.array([0.3, 0.0, 0.0])))  # duplicate
    assert tracker.ignored == 2 and tracker.timestamp == 1.0
    after = tracker.arm(1.0, predict=False)
    np.testing.assert_array_equal(after.hand, before.hand)
    np.testing.assert_array_equal(after.velocities, before.velocities)
    assert tracker.update(1.1, frame())


@pytest.mark.parametrize(
    "joints, named",
    [
        (frame(elbow=[0.0, math.nan, 0.9]), "elbow"),
        (frame(wrist=[0.25, 0.6, math.inf]), "wrist"),
        (frame(hand=[0.33, 0.6]), "hand"),
        (frame(hand_tip=np.zeros((2, 3))), "hand_tip"),
        (frame(shoulder="left"), "shoulder"),
        ({"shoulder": SHOULDER, "elbow": ELBOW, "wrist": WRIST}, "hand"),
        (frame(thumb=TIP), "thumb"),
        (frame(hand=HAND + [2.0, 0.0, 0.0]), "hand"),  # 2 m from the wrist: unit error or swap
    ],
)
def test_bad_frames_are_refused_naming_the_joint_and_leave_the_state(joints, named):
    tracker = SkeletonTracker()
    tracker.update(0.0, frame())
    with pytest.raises(InputError, match=named):
        tracker.update(0.1, joints)
    assert tracker.timestamp == 0.0
    np.testing.assert_array_equal(tracker.arm(0.0).hand, HAND)


def test_bad_times_are_refused():
    tracker = SkeletonTracker()
    for bad in (math.nan, math.inf, "soon", None):
        with pytest.raises(InputError, match="timestamp"):
            tracker.update(bad, frame())
    tracker.update(0.0, frame())
    with pytest.raises(InputError, match="now"):
        tracker.arm(math.nan)
    with pytest.raises(InputError):
        tracker.update(0.1, [SHOULDER, ELBOW, WRIST, HAND])


def test_hand_capsule_ends_at_the_tip_while_it_is_tracked():
    tracker = SkeletonTracker()
    tracker.update(0.0, frame(hand_tip=TIP))
    arm = tracker.arm(0.0)
    np.testing.assert_array_equal(arm.hand, TIP)
    # The tip drops out: kept (predicted) for ``timeout``, then the capsule falls back to the hand.
    tracker.update(0.1, frame())
    np.testing.assert_allclose(tracker.arm(0.1).hand, TIP)
    tracker.update(0.3, frame())
    np.testing.assert_allclose(tracker.arm(0.3).hand, HAND)
    assert tracker.update(0.35, frame(hand_tip=TIP))
    np.testing.assert_allclose(tracker.arm(0.35).hand, TIP)


def test_velocity_of_a_glitch_is_capped_so_the_arm_stays_valid():
    tracker = SkeletonTracker()
    tracker.update(0.0, frame())
    tracker.update(0.01, frame(np.array([0.8, 0.0, 0.0])))  # the whole skeleton jumps 0.8 m in 10 ms
    arm = tracker.arm(0.01)
    assert isinstance(arm, HumanArm)
    speeds = np.linalg.norm(arm.velocities, axis=1)
    assert speeds.max() == pytest.approx(MAX_SPEED)


def test_a_prediction_that_would_tear_the_arm_apart_is_shortened_to_a_valid_arm():
    """Shoulder and hand jump apart between two frames 10 ms apart (an outlier read as a
    manoeuvre): extrapolated 0.2 s the upper arm would be far longer than MAX_ARM_SEGMENT. The
    prediction stops where the longest segment reaches it, and says so in ``shortened``."""
    from vpf_qp.geometry import MAX_ARM_SEGMENT

    tracker = SkeletonTracker()
    tracker.update(0.0, frame())
    assert tracker.arm(0.1).shoulder is not None and tracker.shortened == 0
    tracker.update(0.01, frame(shoulder=SHOULDER + [-0.3, 0.0, 0.3], elbow=ELBOW + [0.1, 0.0, 0.0]))
    free = tracker.arm(0.01, predict=False)
    v = free.velocities
    assert np.linalg.norm((free.elbow + 0.2 * v[1]) - (free.shoulder + 0.2 * v[0])) > MAX_ARM_SEGMENT
    arm = tracker.arm(0.01 + 0.2)
    joints = np.array([arm.shoulder, arm.elbow, arm.wrist, arm.hand])
    lengths = np.linalg.norm(np.diff(joints, axis=0), axis=1)
    assert lengths.max() == pytest.approx(MAX_ARM_SEGMENT, abs=1e-9)
    assert tracker.shortened == 1
    # Along the velocities, as far as the segments allow.
    horizon = (arm.shoulder - free.shoulder) @ v[0] / (v[0] @ v[0])
    assert 0.0 < horizon < 0.2
    np.testing.assert_allclose(joints, np.array([free.shoulder, free.elbow, free.wrist, free.hand]) + horizon * v, atol=1e-12)


def test_tracked_arm_is_the_arm_the_checked_constructor_builds():
    """arm() skips HumanArm's checks (its state satisfies them): every field, capsule and packed
    row equals the checked arm's, read-only, over a stream with the tip coming and going, dropouts
    and shortened predictions; an arm predicted beyond MAX_POSITION still gets the checked
    constructor's error, naming the joint."""
    from vpf_qp.geometry import MAX_POSITION, pack_obstacles

    stream = SkeletonStream(rigid(tip=True), seed=4, noise=NOISE, dropout=0.2, mean_burst=2.0)
    tracker = SkeletonTracker(TrackerConfig(radii=(0.08, 0.065, 0.045)))
    for f in stream.frames(0.0, 2.0):
        tracker.update(f.capture, dict(f.joints) if f.capture < 1.0 else {j: f.joints[j] for j in ARM_JOINTS})
        arm = tracker.arm(f.delivery + 0.05)
        checked = HumanArm(arm.shoulder, arm.elbow, arm.wrist, arm.hand, velocities=arm.velocities, radii=arm.radii)
        for name in (*ARM_JOINTS, "velocities", "radii"):
            np.testing.assert_array_equal(getattr(arm, name), getattr(checked, name))
            assert not getattr(arm, name).flags.writeable
        np.testing.assert_array_equal(pack_obstacles([arm]).a, pack_obstacles([checked]).a)
        np.testing.assert_array_equal(arm._packed, checked._packed)
        for mine, theirs in zip(arm.capsules, checked.capsules, strict=True):
            for name in ("a", "b", "radius", "velocity"):
                np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name))
    far = SkeletonTracker()
    far.update(0.0, frame(np.array([MAX_POSITION - 0.5, 0.0, 0.0])))
    far.update(0.1, frame(np.array([MAX_POSITION - 0.3, 0.0, 0.0])))  # 2 m/s away from the base
    with pytest.raises(InputError, match=r"shoulder: .* more than 100.0 m from the base"):
        far.arm(0.3)


def test_reset_forgets_the_frames():
    tracker = SkeletonTracker()
    tracker.update(1.0, frame())
    tracker.update(0.5, frame())
    tracker.reset()
    assert tracker.arm(1.0) is None and tracker.ignored == 0
    assert tracker.update(0.5, frame())


# --- the interacting multiple model -------------------------------------------------------------

ONSET, REACH_TIME, REACH = 3.0, 0.4, 0.5  # s, s, m: a minimum-jerk reach peaking at 2.3 m/s


def reach(offset) -> callable:
    """A joint standing still until ``ONSET``, then reaching ``REACH`` m along x."""
    def position(t):
        s = min(max((t - ONSET) / REACH_TIME, 0.0), 1.0)
        return offset + np.array([REACH * (10 * s**3 - 15 * s**4 + 6 * s**5), 0.0, 0.0])
    return position


REACHING_ARM = {name: reach(p) for name, p in (("shoulder", SHOULDER), ("elbow", ELBOW), ("wrist", WRIST), ("hand", HAND))}
SINGLE = TrackerConfig(acceleration_noise=1.0, manoeuvre_noise=None)  # the default before the IMM


def test_imm_config_is_validated_and_lists_its_models():
    assert TrackerConfig().process_noises == (0.05, 30.0)
    assert TrackerConfig(manoeuvre_noise=None).process_noises == (0.05,)
    for bad in ({"manoeuvre_noise": 0.0}, {"manoeuvre_noise": math.nan}, {"manoeuvre_rate": 0.0},
                {"settle_rate": -1.0}, {"settle_rate": "2"}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            TrackerConfig(**bad)
    assert SkeletonTracker(TrackerConfig(manoeuvre_noise=None)).manoeuvre_probability == 0.0
    assert SkeletonTracker().manoeuvre_probability == pytest.approx(1 / 3)  # the chain's 1/s : 2/s


def test_imm_of_two_equal_models_is_the_single_filter():
    """With the same q in both models the mixing has no spread and the likelihoods are equal: the
    estimate is the plain Kalman filter's and the model probabilities stay at the chain's."""
    stream = SkeletonStream(rigid(tip=True), seed=9, noise=NOISE, dropout=0.2, mean_burst=2.0)
    single = SkeletonTracker(SINGLE)
    twin = SkeletonTracker(TrackerConfig(acceleration_noise=1.0, manoeuvre_noise=1.0, manoeuvre_rate=0.5, settle_rate=3.0))
    for f in stream.frames(0.0, 3.0):
        joints = dict(f.joints) if f.capture < 1.0 or f.capture > 2.0 else {j: f.joints[j] for j in ARM_JOINTS}
        assert single.update(f.capture, joints) == twin.update(f.capture, joints)
        a, b = single.arm(f.delivery), twin.arm(f.delivery)
        np.testing.assert_allclose([getattr(b, j) for j in ARM_JOINTS], [getattr(a, j) for j in ARM_JOINTS], atol=1e-12)
        np.testing.assert_allclose(b.velocities, a.velocities, atol=1e-10)
        assert twin.manoeuvre_probability == pytest.approx(0.5 / 3.5, abs=1e-12)


def _textbook_imm(config: TrackerConfig, frames) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The IMM written out as in Bar-Shalom, Li and Kirubarajan (2001, 11.6.6), one joint and one
    model at a time with explicit 2x2 matrices; one mode for the arm, the spread averaged over
    the coordinates. Per frame: the combined positions (4, 3), velocities (4, 3) and the
    manoeuvre probability."""
    q, r2 = config.process_noises, config.measurement_noise**2
    up, down = config.manoeuvre_rate, config.settle_rate
    mu = np.array([down, up]) / (up + down)
    x = P = t_prev = None
    out = []
    for t, Z in frames:
        if x is None:
            x = [[np.vstack([Z[n], np.zeros(3)]) for n in range(4)] for _ in range(2)]
            P = [[np.diag([r2, config.initial_speed**2]) for _ in range(4)] for _ in range(2)]
        else:
            dt = t - t_prev
            moved = (1.0 - math.exp(-(up + down) * dt)) / (up + down)
            Pi = np.array([[1 - up * moved, up * moved], [down * moved, 1 - down * moved]])
            c = Pi.T @ mu
            W = Pi * mu[:, None] / c[None, :]
            x0 = [[sum(W[i, j] * x[i][n] for i in range(2)) for n in range(4)] for j in range(2)]
            P0 = [[sum(W[i, j] * (P[i][n] + (x[i][n] - x0[j][n]) @ (x[i][n] - x0[j][n]).T / 3) for i in range(2))
                   for n in range(4)] for j in range(2)]
            F = np.array([[1.0, dt], [0.0, 1.0]])
            log_l = np.zeros(2)
            for j in range(2):
                Q = q[j] * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
                for n in range(4):
                    xj, Pj = F @ x0[j][n], F @ P0[j][n] @ F.T + Q
                    S = Pj[0, 0] + r2
                    K = Pj[:, 0] / S
                    innovation = Z[n] - xj[0]
                    x[j][n], P[j][n] = xj + np.outer(K, innovation), Pj - np.outer(K, Pj[0])
                    log_l[j] += -0.5 * innovation @ innovation / S - 1.5 * math.log(2 * math.pi * S)
            mu = c * np.exp(log_l - log_l.max())
            mu /= mu.sum()
        t_prev = t
        positions = sum(mu[j] * np.array([x[j][n][0] for n in range(4)]) for j in range(2))
        velocities = sum(mu[j] * np.array([x[j][n][1] for n in range(4)]) for j in range(2))
        out.append((positions, velocities, mu[1]))
    return out


def test_imm_matches_the_textbook_equations_over_a_noisy_reach():
    """Two models that differ (the default q), frames at irregular intervals through a reach:
    mixing, spread, predict, correct and Bayes' rule as the textbook writes them."""
    config = TrackerConfig()
    stream = SkeletonStream(REACHING_ARM, seed=3, noise=NOISE, dropout=0.2, mean_burst=2.0)
    frames = [(f.capture, np.array([f.joints[j] for j in ARM_JOINTS])) for f in sorted(
        stream.frames(ONSET - 0.5, ONSET + 1.0), key=lambda f: f.capture)]
    tracker = SkeletonTracker(config)
    seen = []
    for (t, Z), (positions, velocities, manoeuvre) in zip(frames, _textbook_imm(config, frames)):
        assert tracker.update(t, dict(zip(ARM_JOINTS, Z)))
        arm = tracker.arm(t, predict=False)
        np.testing.assert_allclose([getattr(arm, j) for j in ARM_JOINTS], positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(arm.velocities, velocities, rtol=0, atol=1e-10)
        assert tracker.manoeuvre_probability == pytest.approx(manoeuvre, abs=1e-10)
        seen.append(manoeuvre)
    assert min(seen) < 0.05 and max(seen) > 0.95  # both models carried the estimate at some point


def test_imm_model_transition_is_the_exact_markov_chain():
    from scipy.linalg import expm

    tracker = SkeletonTracker(TrackerConfig(manoeuvre_noise=30.0, manoeuvre_rate=0.7, settle_rate=2.5))
    generator = np.array([[-0.7, 0.7], [2.5, -2.5]])
    for dt in (1e-4, 1 / 30, 0.2, 5.0):
        np.testing.assert_allclose(tracker._transition(dt), expm(generator * dt), atol=1e-14)


def _reach_runs(config: TrackerConfig, seeds: int = 8) -> dict[str, np.ndarray]:
    """A 100 Hz loop over :data:`REACHING_ARM`'s stream per seed: per tick (rows: seeds) the
    time from the onset, the tracked hand, its velocity, the truth and the manoeuvre
    probability."""
    ticks = np.arange(0.0, ONSET + REACH_TIME + 0.5, 0.01)
    out = {"t": ticks - ONSET, "hand": [], "velocity": [], "truth": [], "manoeuvre": []}
    for seed in range(seeds):
        stream = SkeletonStream(REACHING_ARM, seed=seed, noise=NOISE, latency=(0.05, 0.1))
        tracker, frames, i = SkeletonTracker(config), stream.frames(0.0, ticks[-1]), 0
        rows = {key: [] for key in ("hand", "velocity", "truth", "manoeuvre")}
        for now in ticks:
            while i < len(frames) and frames[i].delivery <= now:
                tracker.update(frames[i].capture, frames[i].joints)
                i += 1
            arm = tracker.arm(now)
            rows["hand"].append(arm.hand if arm is not None else np.full(3, np.nan))
            rows["velocity"].append(arm.velocities[3] if arm is not None else np.full(3, np.nan))
            rows["truth"].append(stream.truth(now)["hand"])
            rows["manoeuvre"].append(tracker.manoeuvre_probability)
        for key, value in rows.items():
            out[key].append(value)
    return {key: np.array(value) for key, value in out.items()}


def _standing_speed(runs) -> float:
    """Median tracked hand speed (m/s) over the second before the reach."""
    still = (runs["t"] >= -2.0) & (runs["t"] < -0.1)
    return float(np.median(np.linalg.norm(runs["velocity"][:, still], axis=-1)))


def _pickup(runs) -> float:
    """Seconds from the onset until the seed-averaged tracked speed along the reach passes half
    the peak: the filter's lag with the noise averaged out."""
    mean = runs["velocity"][:, :, 0].mean(axis=0)
    return float(runs["t"][np.flatnonzero((runs["t"] >= 0.0) & (mean > 0.5 * 1.875 * REACH / REACH_TIME))[0]])


def test_default_imm_stills_a_standing_person_and_picks_a_fast_reach_up_sooner():
    """Against one filter of q = 1: a standing person's velocity noise below half, a fast reach's
    seed-averaged lag 20 ms shorter or more, the hand predicted during it no worse."""
    single, imm = _reach_runs(SINGLE), _reach_runs(TrackerConfig())
    assert _standing_speed(imm) < 0.5 * _standing_speed(single)
    assert _pickup(imm) <= _pickup(single) - 0.02
    reach = (imm["t"] >= 0.0) & (imm["t"] <= REACH_TIME + 0.3)
    error = lambda runs: rms(runs["hand"][:, reach] - runs["truth"][:, reach])
    assert error(imm) <= error(single)
    # Every run sees the reach as a manoeuvre (its start and its stop), the standing person not.
    assert np.all(imm["manoeuvre"][:, reach].max(axis=1) > 0.8)
    assert np.median(imm["manoeuvre"][:, imm["t"] < -0.1]) < 0.05


def test_the_manoeuvre_model_is_what_picks_the_reach_up():
    """The steady model alone (q = 0.05, no manoeuvre model) is as quiet but lags the fast reach."""
    steady, imm = _reach_runs(TrackerConfig(manoeuvre_noise=None)), _reach_runs(TrackerConfig())
    assert _standing_speed(imm) == pytest.approx(_standing_speed(steady), rel=0.15)
    assert _pickup(imm) <= _pickup(steady) - 0.03


# --- the stream simulator -----------------------------------------------------------------------


def test_stream_is_reproducible_by_seed():
    make = lambda seed: SkeletonStream(rigid(tip=True), seed=seed, dropout=0.1, mean_burst=3.0)
    a, b, c = make(7).frames(0.0, 3.0), make(7).frames(0.0, 3.0), make(8).frames(0.0, 3.0)
    assert [f.capture for f in a] == [f.capture for f in b]
    assert [f.delivery for f in a] == [f.delivery for f in b]
    assert all(np.array_equal(x.joints[j], y.joints[j]) for x, y in zip(a, b) for j in x.joints)
    assert [f.capture for f in a] != [f.capture for f in c] or any(
        not np.array_equal(x.joints["hand"], y.joints["hand"]) for x, y in zip(a, c)
    )


def test_stream_timing_noise_latency_and_delivery_order():
    stream = SkeletonStream(rigid(), seed=1, noise=0.02, latency=(0.05, 0.1))
    frames = stream.frames(1.0, 11.0)
    assert len(frames) == 300 and all(isinstance(f, Frame) for f in frames)
    captures = np.sort([f.capture for f in frames])
    np.testing.assert_allclose(np.diff(captures), 1 / 30.0)
    latency = np.array([f.delivery - f.capture for f in frames])
    assert latency.min() >= 0.05 and latency.max() <= 0.1
    deliveries = [f.delivery for f in frames]
    assert deliveries == sorted(deliveries)
    assert any(np.diff([f.capture for f in frames]) < 0)  # 50 ms of jitter reorders 30 Hz frames
    errors = [f.joints["wrist"] - stream.truth(f.capture)["wrist"] for f in frames]
    assert rms(errors) == pytest.approx(0.02, rel=0.1)


@pytest.mark.parametrize("dropout, mean_burst", [(0.1, 1.0), (0.2, 4.0)])
def test_stream_dropouts_have_the_requested_rate_and_burst_length(dropout, mean_burst):
    stream = SkeletonStream(rigid(), seed=2, dropout=dropout, mean_burst=mean_burst)
    index = np.round(np.sort([f.capture for f in stream.frames(0.0, 600.0)]) * 30).astype(int)
    assert 1 - index.size / 18000 == pytest.approx(dropout, abs=0.015)
    gaps = np.diff(index) - 1
    assert gaps[gaps > 0].mean() == pytest.approx(mean_burst, rel=0.1)


def test_dropout_does_not_change_the_noise_of_kept_frames():
    clean = {f.capture: f for f in SkeletonStream(rigid(), seed=4).frames(0.0, 2.0)}
    lossy = SkeletonStream(rigid(), seed=4, dropout=0.3, mean_burst=2.0).frames(0.0, 2.0)
    assert 0 < len(lossy) < len(clean)
    assert all(np.array_equal(f.joints["hand"], clean[f.capture].joints["hand"]) for f in lossy)


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"trajectories": {"shoulder": lambda t: SHOULDER}}, "missing"),
        ({"trajectories": {**rigid(), "knee": lambda t: SHOULDER}}, "knee"),
        ({"trajectories": {**rigid(), "hand": HAND}}, "hand"),
        ({"trajectories": {**rigid(), "hand": lambda t: HAND[:2]}}, "hand"),
        ({"rate": 0.0}, "rate"),
        ({"noise": -0.01}, "noise"),
        ({"dropout": 1.0}, "dropout"),
        ({"mean_burst": 0.5}, "mean_burst"),
        ({"latency": (0.1, 0.05)}, "latency"),
        ({"latency": (-0.1, 0.05)}, "latency"),
    ],
)
def test_stream_rejects_bad_arguments(kwargs, named):
    args = {"trajectories": rigid(), "seed": 0, **kwargs}
    with pytest.raises(InputError, match=named):
        SkeletonStream(args.pop("trajectories"), **args)
