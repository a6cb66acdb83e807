"""Accuracy of the skeleton tracker on a simulated stream: a person standing still, then reaching.

The arm stands for ``STAND`` s, then the hand (wrist, elbow and shoulder with it) reaches 0.5 m
along x on a minimum-jerk profile: *fast* in 0.4 s (peak 2.3 m/s), or *slow* in 2.34 s (peak
0.4 m/s). The stream is :class:`~vpf_qp.tracking.SkeletonStream`'s default sensor (30 Hz,
1.5 cm, 50-100 ms of latency), seeded. A 100 Hz control loop feeds the tracker the frames
delivered by each tick and reads the arm predicted to the tick, as the planner does. Per
tracker:

* *standing |v|*: the tracked hand speed (m/s) while the person stands, the noise that a
  velocity damper or a yield term reacts to (median and p95 over the ticks);
* *pickup*: from the reach's onset to the tick at which the tracked hand velocity along the
  reach, *averaged over the seeds*, passes half the reach's peak speed (s). The average takes
  the noise out, so this is the filter's lag (the latency is in it); the true speed passes half
  its peak after 0.10 s (fast) and 0.59 s (slow);
* *error*: the predicted hand position against the truth during the reach and 0.3 s after it
  (m, RMS over the coordinates and the largest norm), and the tracked hand velocity against
  the truth over the same ticks (m/s, RMS over the coordinates);
* *update*: the time of one ``update`` (µs, median and p99; the machine may be loaded).

    python benchmarks/tracker.py [--seeds 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vpf_qp.tracking import SkeletonStream, SkeletonTracker, TrackerConfig

STAND = 2.0  # s before the reach
REACH = 0.5  # m along x
DURATIONS = {"fast": 0.4, "slow": 2.34}  # s: peaks of 2.3 and 0.4 m/s
PEAK = 1.875  # a minimum-jerk profile's peak speed over its mean speed
TICK = 0.01  # s: the control loop's period
JOINTS = {"shoulder": [0.0, 0.6, 1.2], "elbow": [0.0, 0.6, 0.9], "wrist": [0.25, 0.6, 0.9], "hand": [0.33, 0.6, 0.9]}
TRACKERS = {
    "one model, q = 1 (the default before the IMM)": TrackerConfig(acceleration_noise=1.0, manoeuvre_noise=None),
    "one model, q = 10": TrackerConfig(acceleration_noise=10.0, manoeuvre_noise=None),
    "IMM, q = 1 / 30": TrackerConfig(acceleration_noise=1.0),
    "IMM, q = 0.05 / 30 (TrackerConfig())": TrackerConfig(),
}


def minimum_jerk(start, duration: float):
    """A joint standing at ``start`` until ``STAND``, then moving ``REACH`` along x in ``duration``:
    ``t -> (position, velocity)``."""
    start = np.array(start, dtype=float)

    def state(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min(max((t - STAND) / duration, 0.0), 1.0)
        x = REACH * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = REACH * 30 * s**2 * (1 - s) ** 2 / duration
        return start + np.array([x, 0.0, 0.0]), np.array([v, 0.0, 0.0])

    return state


def measure(config: TrackerConfig, kind: str, seed: int) -> dict[str, np.ndarray]:
    """One seeded run of ``kind``: per tick the time from the onset, the tracked and the true
    hand position and velocity; and the update times (µs)."""
    duration = DURATIONS[kind]
    states = {name: minimum_jerk(p, duration) for name, p in JOINTS.items()}
    stream = SkeletonStream({name: (lambda t, f=f: f(t)[0]) for name, f in states.items()}, seed=seed)
    tracker = SkeletonTracker(config)
    frames = stream.frames(0.0, STAND + duration + 1.0)
    ticks = np.arange(0.0, STAND + duration + 0.3, TICK)
    hand = np.full((len(ticks), 2, 3), np.nan)  # tracked position, velocity
    truth = np.array([np.concatenate(states["hand"](t)).reshape(2, 3) for t in ticks])
    updates, i = [], 0
    for k, now in enumerate(ticks):
        while i < len(frames) and frames[i].delivery <= now:
            t0 = time.perf_counter_ns()
            tracker.update(frames[i].capture, frames[i].joints)
            updates.append((time.perf_counter_ns() - t0) / 1e3)
            i += 1
        arm = tracker.arm(now)
        if arm is not None:
            hand[k] = arm.hand, arm.velocities[3]
    return {"t": ticks - STAND, "hand": hand, "truth": truth, "update": np.array(updates)}


def row(name: str, config: TrackerConfig, seeds: int) -> str:
    """The table row of one tracker."""
    runs = {kind: [measure(config, kind, seed) for seed in range(seeds)] for kind in DURATIONS}
    standing = np.concatenate([np.linalg.norm(run["hand"][(run["t"] >= -1.0) & (run["t"] < -0.1), 1], axis=1)
                               for rs in runs.values() for run in rs])
    updates = np.concatenate([run["update"] for rs in runs.values() for run in rs])
    cells = [name, f"{np.median(standing):.3f} / {np.percentile(standing, 95):.3f}"]
    for kind, rs in runs.items():
        t = rs[0]["t"]
        reach = (t >= 0.0) & (t <= DURATIONS[kind] + 0.3)
        mean_speed = np.mean([run["hand"][:, 1, 0] for run in rs], axis=0)
        passed = np.flatnonzero((t >= 0.0) & (mean_speed > 0.5 * PEAK * REACH / DURATIONS[kind]))
        error = np.concatenate([run["hand"][reach, 0] - run["truth"][reach, 0] for run in rs])
        velocity = np.concatenate([run["hand"][reach, 1] - run["truth"][reach, 1] for run in rs])
        cells += [f"{t[passed[0]]:.2f}" if passed.size else "never",
                  f"{np.sqrt(np.mean(error**2)):.3f} / {np.linalg.norm(error, axis=1).max():.3f}, "
                  f"{np.sqrt(np.mean(velocity**2)):.3f}"]
    cells.append(f"{np.median(updates):.0f} / {np.percentile(updates, 99):.0f}")
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="seeded runs per tracker and reach")
    args = parser.parse_args(argv)
    print(f"SkeletonStream defaults (30 Hz, 1.5 cm, 50-100 ms), a 100 Hz loop, {args.seeds} seeds per tracker "
          "and reach\n")
    print("| tracker | standing \\|v\\| median / p95 (m/s) | fast: pickup (s) | fast: error RMS / max (m), "
          "velocity RMS (m/s) | slow: pickup (s) | slow: error RMS / max (m), velocity RMS (m/s) "
          "| update median / p99 (µs) |")
    print("|---|---|---|---|---|---|---|")
    for name, config in TRACKERS.items():
        print(row(name, config, args.seeds))


if __name__ == "__main__":
    main()
