#!/usr/bin/env python3
"""The Python module's overhead: agent steps/s of one hands.make() env driven from Python
(env.step(actions) per agent step, copy=True and copy=False) against the same env stepped by
C++'s own loop (Env._cpp_loop: Batch::step then Atlas::draw per agent step, as `hands run`; the same pool of
uniform random actions), in one process, in interleaved blocks of rotating order, so all drivers
see the same machine load.

    PYTHONPATH=build/release/python /usr/bin/python3 bench/bench_python.py \
        [--task button-press] [--envs 32] [--cameras h,3] [--size 84] [--steps 100] [--reps 5]

Prints the CPU (lscpu's model name), the load average, the median agent steps/s of each driver
and the overhead (1 - python / C++) of each Python driver.
"""
import argparse
import os
import platform
import statistics
import subprocess
import time

import numpy as np

import hands


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown"


def python_block(env, pool, steps):
    """(wall seconds, process CPU seconds) of `steps` Python-driven agent steps."""
    c0, t0 = time.process_time(), time.perf_counter()
    for t in range(steps):
        env.step(pool[t % len(pool)])
    return time.perf_counter() - t0, time.process_time() - c0


def cpp_block(env, pool, steps):
    c0 = time.process_time()
    wall = env._core._cpp_loop(pool, steps)
    return wall, time.process_time() - c0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="button-press")
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--cameras", default="h,3")
    ap.add_argument("--size", type=int, default=84)
    ap.add_argument("--steps", type=int, default=100, help="agent steps per block")
    ap.add_argument("--reps", type=int, default=5, help="interleaved repetitions of the three blocks")
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args()

    envs = {copy: hands.make(args.task, args.envs, cameras=args.cameras, size=args.size, seed=0,
                             threads=args.threads, copy=copy) for copy in (True, False)}
    for e in envs.values():
        e.reset()
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, envs[True].action_space.shape).astype(np.float32) for _ in range(64)]
    # Warm-up: page in buffers, spin up the render threads.
    python_block(envs[True], pool, 10)
    python_block(envs[False], pool, 10)
    pool_array = np.stack(pool)
    cpp_block(envs[True], pool_array, 10)

    rates = {"cpp": [], "python_copy": [], "python_view": []}
    cpu_us = {k: [] for k in rates}  # process CPU (every thread) per agent step
    n = args.envs * args.steps
    drivers = {"cpp": lambda: cpp_block(envs[True], pool_array, args.steps),
               "python_copy": lambda: python_block(envs[True], pool, args.steps),
               "python_view": lambda: python_block(envs[False], pool, args.steps)}
    order = list(drivers)
    for rep in range(args.reps):
        # The same actions for every driver; the order rotates so no driver always runs first.
        for key in order[rep % 3:] + order[:rep % 3]:
            wall, cpu = drivers[key]()
            rates[key].append(n / wall)
            cpu_us[key].append(1e6 * cpu / n)

    med = {k: statistics.median(v) for k, v in rates.items()}
    print(f"CPU: {cpu_name()}, {os.cpu_count()} logical CPUs; load average {os.getloadavg()}")
    print(f"{args.task}, {args.envs} envs, cameras {args.cameras} at {args.size}x{args.size}, threads "
          f"{args.threads or 'all'}; {args.reps} x {args.steps} agent steps per driver, interleaved")
    for k, v in rates.items():
        print(f"  {k:12s} median {med[k]:8.0f} agent steps/s, {statistics.median(cpu_us[k]):7.1f} CPU us per "
              f"agent step   (rates: {', '.join(f'{x:.0f}' for x in v)})")
    for k in ("python_copy", "python_view"):
        # Per repetition too: the blocks of one repetition ran back to back under the same load.
        per_rep = [1 - p / c for p, c in zip(rates[k], rates["cpp"])]
        print(f"  overhead {k:12s} {100 * (1 - med[k] / med['cpp']):5.1f} % of the C++ loop's rate "
              f"(median of per-repetition ratios {100 * statistics.median(per_rep):5.1f} %); CPU per agent step "
              f"{100 * (statistics.median(cpu_us[k]) / statistics.median(cpu_us['cpp']) - 1):+5.1f} %")


if __name__ == "__main__":
    main()
