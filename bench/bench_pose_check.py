"""Pose checking speed on one core: the compiled kernel against the numpy baseline.

    .venv/bin/python bench/bench_pose_check.py [--runs 7]

Times checking of seeded random poses against all four constraints, starting from
pose parameters: ``violation_mask`` (the kernel ``modur pose check`` uses), the
validity-only kernel with early exit that the workspace sampler uses, and the
loop-free numpy version ``check_vectors_reference`` (with ``pose_to_vectors``).
Prints medians of several runs and the ratios.
"""

from __future__ import annotations

import argparse
import math

import _common  # noqa: F401  (one core: NUMBA_NUM_THREADS=1 before numba loads)
import numpy as np
from _common import median_time

from kinematics import _workspace_kernels as kernels
from kinematics.constraints import DEFAULT_LIMITS, check_vectors_reference, violation_mask
from kinematics.module import pose_to_vectors


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            rng.uniform(-math.pi / 6, math.pi / 2, n),
            np.arcsin(rng.uniform(-0.5, 1.0, n)),
            rng.uniform(0.0, 2 * math.pi, n),
            np.arcsin(rng.uniform(-0.5, 1.0, n)),
            rng.uniform(0.0, 2 * math.pi, n),
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--n", type=int, default=2_000_000, help="poses per kernel run")
    parser.add_argument("--n-numpy", type=int, default=400_000, help="poses per numpy run")
    args = parser.parse_args()

    poses = _poses(args.n)
    kernel = median_time(lambda: violation_mask(poses), args.runs)

    # the workspace sampler's validity-only kernel on the same poses, as its uniforms
    lo = np.array([-math.pi / 6, -1.0, 0.0, -1.0, 0.0])
    span = np.array([2 * math.pi / 3, 2.0, 2 * math.pi, 2.0, 2 * math.pi])
    u = (
        np.column_stack(
            [poses[:, 0], np.sin(poses[:, 1]), poses[:, 2], np.sin(poses[:, 3]), poses[:, 4]]
        )
        - lo
    ) / span
    reached, witness = np.zeros(90 * 180, dtype=bool), np.zeros((90 * 180, 5))

    def sampler() -> int:
        return int(
            kernels.sample_reach(
                u,
                lo,
                span,
                2,
                90,
                180,
                90 / math.pi,
                *DEFAULT_LIMITS.kernel_args(),
                reached,
                witness,
            )
        )

    early = median_time(sampler, args.runs)
    small = poses[: args.n_numpy]
    numpy_s = median_time(lambda: check_vectors_reference(pose_to_vectors(small)), args.runs)

    rate_kernel = args.n / kernel
    rate_early = args.n / early
    rate_numpy = args.n_numpy / numpy_s
    valid = float(np.mean(violation_mask(poses) == 0))
    print(f"pose checking on one core, medians of {args.runs} runs ({valid:.1%} of poses valid)")
    print(f"  violation_mask (all four, named):   {rate_kernel / 1e6:6.2f} M poses/s")
    print(f"  workspace sampler (valid, early exit): {rate_early / 1e6:6.2f} M poses/s")
    print(f"  check_vectors_reference (numpy):    {rate_numpy / 1e6:6.2f} M poses/s")
    print(
        f"  ratio kernel / numpy: {rate_kernel / rate_numpy:.1f}x; "
        f"sampler / numpy: {rate_early / rate_numpy:.1f}x"
    )
    print(f"  target >= 2 M poses/s: {'met' if rate_kernel >= 2e6 else 'NOT met'}")


if __name__ == "__main__":
    main()
