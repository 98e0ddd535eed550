#!/usr/bin/env python3
"""Time one EM-MPC control step with LightGBM's own Booster.predict as the model, for the
side-by-side ratio with the root `control_step` bench (`cargo bench -p sampo --bench
control_step`).

The step is the bench's: the paper's settings (horizon N = 6, M_I = 5 iterations, M_s = 50
samples: 1,500 model evaluations in 30 batched Booster.predict calls of 50 rows), a Gaussian
policy over the horizon with a full covariance, the paper's sigmoid-rank elite weights
(alpha = 0.4, phi = 0.02), inputs clipped to the PWM range [40, 60], quadratic tracking of
v = 4 with an input penalty 0.01 (u - 50)^2, on the same model files
(crates/sampo-trees/benches/data/paper_{2,12}f.txt: v(k), u(k) -> v(k+1), and six lags of each).
The NumPy bookkeeping around the predictions is vectorised, so the time is mostly LightGBM's.

Prints the best-of-repeats time per control step (wall clock, as criterion measures, and process
CPU time, which other processes on a shared machine disturb less) and the time spent inside
Booster.predict.

Run from the repository root: python3 scripts/lightgbm_control_step.py [--repeats 7] [--steps 20]
Needs lightgbm 4.x and numpy; never needed by CI.
"""

import argparse
import os
import time

import lightgbm as lgb
import numpy as np

DATA = os.path.join("crates", "sampo-trees", "benches", "data")
HORIZON, ITERATIONS, SAMPLES = 6, 5, 50
ALPHA, PHI = 0.4, 0.02
PWM_MIN, PWM_MAX, PWM_NEUTRAL = 40.0, 60.0, 50.0
V_REFERENCE, INPUT_WEIGHT, INITIAL_VARIANCE = 4.0, 0.01, 16.0


class Step:
    """One EM-MPC control step on a NARX model over `lags` lags of v and of u."""

    def __init__(self, booster, lags, seed=0):
        self.booster, self.lags = booster, lags
        self.rng = np.random.default_rng(seed)
        self.mean = np.full(HORIZON, PWM_NEUTRAL)
        elites = int(np.ceil(ALPHA * SAMPLES))
        weights = 1.0 / (1.0 + np.exp(PHI * np.arange(1, elites + 1)))
        self.weights = weights / weights.sum()
        self.predict_seconds = 0.0

    def predict(self, rows):
        start = time.perf_counter()
        out = self.booster.predict(rows, num_threads=1)
        self.predict_seconds += time.perf_counter() - start
        return out

    def run(self, v_history, u_history):
        """Optimise from the lags (newest first) and return the first input."""
        lags = self.lags
        cov = np.eye(HORIZON) * INITIAL_VARIANCE
        mean = self.mean.copy()
        for _ in range(ITERATIONS):
            u = self.rng.multivariate_normal(mean, cov, SAMPLES, method="cholesky")
            u = np.clip(u, PWM_MIN, PWM_MAX)
            v_lags = np.tile(v_history, (SAMPLES, 1))
            u_lags = np.tile(u_history, (SAMPLES, 1))
            cost = np.zeros(SAMPLES)
            for k in range(HORIZON):
                # u(k) enters as the newest input lag.
                u_lags = np.concatenate([u[:, k : k + 1], u_lags[:, : lags - 1]], axis=1)
                rows = np.concatenate([v_lags, u_lags], axis=1)
                v_next = self.predict(rows)
                v_lags = np.concatenate([v_next[:, None], v_lags[:, : lags - 1]], axis=1)
                cost += (v_next - V_REFERENCE) ** 2 + INPUT_WEIGHT * (u[:, k] - PWM_NEUTRAL) ** 2
            order = np.argsort(cost, kind="stable")[: len(self.weights)]
            elite = u[order]
            mean = self.weights @ elite
            centred = elite - mean
            cov = (centred * self.weights[:, None]).T @ centred + 1e-9 * np.eye(HORIZON)
        # Warm start: shift the mean by one step, repeating the last input.
        self.mean = np.concatenate([mean[1:], mean[-1:]])
        return mean[0]


def time_model(features, repeats, steps):
    booster = lgb.Booster(model_file=os.path.join(DATA, f"paper_{features}f.txt"))
    lags = features // 2
    v_history, u_history = np.zeros(lags), np.full(lags, PWM_NEUTRAL)
    step = Step(booster, lags)
    step.run(v_history, u_history)  # warm-up
    best_wall = best_cpu = best_predict = float("inf")
    for _ in range(repeats):
        step.predict_seconds = 0.0
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            step.run(v_history, u_history)
        best_wall = min(best_wall, (time.perf_counter() - start) / steps)
        best_cpu = min(best_cpu, (time.process_time() - start_cpu) / steps)
        best_predict = min(best_predict, step.predict_seconds / steps)
    print(
        f"control_step_narx_paper_{features}f/lightgbm: {best_wall * 1e3:.3f} ms per step "
        f"(CPU {best_cpu * 1e3:.3f} ms; Booster.predict {best_predict * 1e3:.3f} ms, "
        f"{best_predict / (HORIZON * ITERATIONS * SAMPLES) * 1e9:.0f} ns per row)"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    for features in (2, 12):
        time_model(features, args.repeats, args.steps)


if __name__ == "__main__":
    main()
