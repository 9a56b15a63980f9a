"""Does a threaded vector-env step slow torch down? torch.tanh timed before and after one.

    python -m benchmarks.numba_threads_vs_torch [--calls 30]

For each setting (numba's default threading layer; ``OMP_WAIT_POLICY=passive``;
``NUMBA_THREADING_LAYER=workqueue``) a fresh Python process times ``torch.tanh`` of a (256, 64)
float32 tensor (one torch thread, the median per call over ``--calls`` calls), then makes the native
vector env with ``parallel=True`` (8 envs) and steps it once, and times ``torch.tanh`` again. With
numba's OpenMP layer its worker threads spin for a while after a threaded region and take the CPU
from torch on a machine with few cores; the other two settings are the remedies that
``titan_env.vector`` and ``agents.vec_adapter`` document.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

CHILD = """
import statistics, sys, time
import numpy as np, torch
torch.set_num_threads(1)
x = torch.full((256, 64), 0.5)
def tanh_us(calls):
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        torch.tanh(x)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6
import gymnasium as gym, numba, titan_env
calls = int(sys.argv[1])
before = tanh_us(calls)
venv = gym.make_vec(titan_env.ENV_ID, num_envs=8, parallel=True)
venv.reset(seed=0)
venv.step(np.zeros((8, 2)))
after = tanh_us(calls)
print(f"{numba.threading_layer():>10} {before:>12.1f} {after:>12.1f}")
"""

SETTINGS = {
    "numba default layer": {},
    "OMP_WAIT_POLICY=passive": {"OMP_WAIT_POLICY": "passive"},
    "NUMBA_THREADING_LAYER=workqueue": {"NUMBA_THREADING_LAYER": "workqueue"},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=int, default=30)
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()}")
    print(f"{'setting':<34} {'layer':>10} {'before [us]':>12} {'after [us]':>12}  (median torch.tanh, (256, 64))")
    for name, extra in SETTINGS.items():
        env = {**os.environ, **extra}
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(args.calls)], env=env, capture_output=True, text=True, check=True
        )
        print(f"{name:<34} {out.stdout.rstrip()}")


if __name__ == "__main__":
    main()
