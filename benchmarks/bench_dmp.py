"""Speed of the batched torch DMP against looping a reference NumPy DMP.

Workload (issue 3): open-loop rollouts of 1,024 trajectories x 3 skills x 150 time steps x 3
dimensions on the CPU, plus the backward pass to (start, goal, duration). The reference is
`movement_primitives` (dfki-ric, BSD; installed with the test extra only), looped over a sample of
the same trajectories and extrapolated per trajectory; it computes no gradients, so the
comparison favours it.

    python -m benchmarks.bench_dmp            (or python benchmarks/bench_dmp.py)
    python -m benchmarks.bench_dmp --batch 256 --reference-samples 20
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import median_seconds  # noqa: E402
from lerobot_mila.primitives import DMP, DMPConfig  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--skills", type=int, default=3)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--dim", type=int, default=3)
    parser.add_argument("--dt", type=float, default=0.01, help="time between output steps (s)")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--reference-samples", type=int, default=50,
                        help="trajectories the reference loops over (then extrapolated)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch intra-op threads; 1 (default) compares core for core with the "
                             "single-threaded reference, and avoids the stalls of 2 threads on a busy 2-core machine")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    dtype = getattr(torch, args.dtype)
    rng = np.random.default_rng(0)
    # movement_primitives' constants, so both sides solve the same equations (DMPConfig docs).
    config = DMPConfig(n_basis=10, stiffness=25.0 * 6.25, damping=25.0, basis_overlap=0.8)
    weights = torch.tensor(rng.normal(0.0, 200.0, (args.skills, args.dim, config.n_basis)))
    dmp = DMP.from_weights(weights, config).to(dtype)

    b, c, d = args.batch, args.skills, args.dim
    xi0 = torch.tensor(rng.uniform(-0.5, 0.5, (b, c, d)), dtype=dtype, requires_grad=True)
    goal = torch.tensor(rng.uniform(-0.5, 0.5, (b, c, d)), dtype=dtype, requires_grad=True)
    tau = torch.tensor(rng.uniform(1.0, 2.0, (b, c)), dtype=dtype, requires_grad=True)
    times = torch.arange(args.steps, dtype=dtype) * args.dt

    def forward_backward():
        positions = dmp.rollout(xi0, goal, tau, times)
        positions.square().sum().backward()
        xi0.grad = goal.grad = tau.grad = None

    def forward_only():
        with torch.no_grad():
            dmp.rollout(xi0, goal, tau, times)

    torch_fb = median_seconds(forward_backward, args.repeats, warmup=2)
    torch_f = median_seconds(forward_only, args.repeats, warmup=2)
    n_traj = b * c
    print(f"torch batched DMP ({args.dtype}, {torch.get_num_threads()} threads): "
          f"{b} x {c} skills x {args.steps} steps x {d} dims")
    print(f"  rollout + backward: {torch_fb * 1e3:8.2f} ms total, {torch_fb / n_traj * 1e6:8.2f} us per trajectory")
    print(f"  rollout only:       {torch_f * 1e3:8.2f} ms total, {torch_f / n_traj * 1e6:8.2f} us per trajectory")
    results = {"torch_forward_backward_s": torch_fb, "torch_forward_s": torch_f, "trajectories": n_traj}

    try:
        from movement_primitives.dmp import DMP as ReferenceDMP
    except ImportError as err:
        print(f"reference skipped: movement_primitives is not importable ({err}); "
              "install the test extra (and pytransform3d, which it imports)")
        return results

    run_t = (args.steps - 1) * args.dt
    samples = min(args.reference_samples, n_traj)
    flat = [(i // c, i % c) for i in range(samples)]
    w_np = weights.numpy()

    def build(int_dt: float):
        # Objects are built outside the timed loop, so only open_loop is timed (conservative:
        # the reference's set-up cost is not counted against it).
        refs = []
        for bi, ci in flat:
            ref = ReferenceDMP(n_dims=d, execution_time=float(tau[bi, ci].detach()), dt=args.dt,
                               n_weights_per_dim=config.n_basis, int_dt=int_dt)
            ref.forcing_term.weights_[:] = w_np[ci]
            ref.configure(start_y=xi0[bi, ci].detach().double().numpy(),
                          goal_y=goal[bi, ci].detach().double().numpy())
            refs.append(ref)
        return refs

    def reference(refs, step_function: str):
        for ref in refs:
            _, y = ref.open_loop(run_t=run_t, step_function=step_function)
            assert y.shape[0] == args.steps, y.shape

    print(f"reference movement_primitives DMP, looped over {samples} trajectories (no gradients, open_loop only):")
    best_ratio = None
    for step_function, int_dt, label in (
        ("rk4-cython", args.dt, "rk4-cython (its default; one RK4 step per output step)"),
        ("rk4", args.dt, "rk4 (NumPy)"),
        ("euler", 1e-3, "euler (NumPy, int_dt = 1 ms, its default)"),
    ):
        try:
            refs = build(int_dt)
            seconds = median_seconds(lambda: reference(refs, step_function), repeats=3, warmup=1) / samples
        except (KeyError, ValueError) as err:
            print(f"  {label}: unavailable ({err})")
            continue
        ratio = seconds / (torch_fb / n_traj)
        best_ratio = ratio if best_ratio is None else min(best_ratio, ratio)
        results[f"reference_{step_function}_s_per_traj"] = seconds
        print(f"  {label:55s} {seconds * 1e6:9.1f} us per trajectory -> "
              f"torch rollout+backward is {ratio:7.0f}x faster per trajectory")
    if best_ratio is not None:
        results["min_speedup"] = best_ratio
        verdict = "meets" if best_ratio >= 50 else "MISSES"
        print(f"summary: torch batched rollout + backward is {best_ratio:.0f}x faster per trajectory than the "
              f"fastest reference loop ({verdict} the 50x target)")
    return results


if __name__ == "__main__":
    main()
