"""Synthetic sensor streams with known truth, for the estimator tests (a helper module, no tests)."""

from __future__ import annotations

import math

import numpy as np

from reflectorcli.sim.ekf import EkfNoise, PoseEKF

DT = 0.02
TRUTH = {"gyro_bias": math.radians(0.05), "compass_bias": math.radians(0.5), "scale": 1.03}


def run(seed: int, *, seconds: float = 60.0, fix_every: int = 5, fix_std=(0.002, 0.002, math.radians(0.05)),
        truth=TRUTH, noise: EkfNoise | None = None) -> tuple[PoseEKF, np.ndarray]:
    """Drive a square-ish loop (1 m/s, a quarter turn every 10 s) with a biased gyro and compass
    and an odometer that under-reads by the scale; fuse exact-covariance fixes every
    ``fix_every`` steps. Returns the filter and the true state at the end."""
    rng = np.random.default_rng(seed)
    noise = noise or EkfNoise()
    x = y = h = 0.0
    ekf = PoseEKF((0.0, 0.0, 0.0), dt=DT, noise=noise, pose_std=(0.002, math.radians(0.05)))
    cov = (fix_std[0] ** 2, 0.0, 0.0, fix_std[1] ** 2, 0.0, fix_std[2] ** 2)
    steps = int(seconds / DT)
    for k in range(steps):
        t = k * DT
        w = (math.pi / 2) / 2.0 if (t % 10.0) >= 8.0 else 0.0  # a quarter turn in 2 s every 10 s
        v = 1.0
        hm = h + 0.5 * w * DT
        x += v * DT * math.cos(hm)
        y += v * DT * math.sin(hm)
        h += w * DT
        odo = v * DT / truth["scale"] * (1.0 + noise.odometer * rng.standard_normal())
        gyro = w + truth["gyro_bias"] + noise.gyro * rng.standard_normal()
        comp = h + truth["compass_bias"] + noise.compass * rng.standard_normal()
        ekf.predict(odo, gyro, comp)
        if (k + 1) % fix_every == 0:
            ekf.cycle()
            fx = (x + fix_std[0] * rng.standard_normal(), y + fix_std[1] * rng.standard_normal(),
                  h + fix_std[2] * rng.standard_normal())
            ekf.innovation(fx, cov)
            ekf.fuse()
    true_state = np.array([x, y, h, truth["gyro_bias"], truth["compass_bias"], truth["scale"]])
    return ekf, true_state


def error(ekf: PoseEKF, truth: np.ndarray) -> np.ndarray:
    est = np.array([ekf.x, ekf.y, ekf.heading, ekf.gyro_bias, ekf.compass_bias, ekf.scale])
    e = est - truth
    e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
    return e
