"""How long `ykgen design` and `ykgen generate` take as the plant's order grows, on random
stable lightly damped plants (ykgen.design.plant.random_stable), run as a user runs them: one command
each, a fresh process (its imports included), whatever threading the BLAS has. With --busy,
as many CPU-bound processes as the machine has cores run alongside. Prints one row per
order; asserts nothing.

    python benchmarks/bench_order.py [--busy] [ORDER ...]      (default: 10 30 50 100 128)
"""
import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

from ykgen.design.plant import MAX_ORDER, random_stable


def _spin(stop):
    while not stop.is_set():
        sum(i * i for i in range(10000))


def _timed(args, cwd):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "ykgen.cli", *args], cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    return dt, (r.stderr.strip().splitlines() or [""])[-1] if r.returncode else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("orders", nargs="*", type=int, default=[10, 30, 50, 100, 128])
    ap.add_argument("--busy", action="store_true", help="load every core with a CPU-bound process meanwhile")
    a = ap.parse_args(argv)
    stop = multiprocessing.Event()
    hogs = [multiprocessing.Process(target=_spin, args=(stop,)) for _ in range(os.cpu_count() or 1)] if a.busy else []
    for h in hogs:
        h.start()
    try:
        print(f"{'busy' if a.busy else 'quiet'} machine, {os.cpu_count()} cores; the order bound is {MAX_ORDER}")
        print("| order | ykgen design (s) | ykgen generate (s) | total (s) |")
        print("|---|---|---|---|")
        with tempfile.TemporaryDirectory() as tmp:
            for n in a.orders:
                g = random_stable(n, seed=n)
                np.savez(Path(tmp) / f"m{n}.npz", A=g.A, B=g.B.reshape(-1, 1), C=g.C.reshape(1, -1), dt=g.dt)
                (Path(tmp) / f"m{n}.toml").write_text(
                    f'name = "m{n}"\n[plant.secondary]\nfile = "m{n}.npz"\n'
                    "[youla]\ntones_hz = [60.0, 75.0, 90.0]\nfilter_order = 2\n")
                t_d, err = _timed(["design", f"m{n}.toml"], tmp)
                if err:
                    print(f"| {n} | refused: {err[:90]} | | |")
                    continue
                t_g, err = _timed(["generate", f"m{n}.toml", "-o", f"g{n}"], tmp)
                print(f"| {n} | {t_d:.2f} | {t_g:.2f} | {t_d + t_g:.2f} |" if not err else f"| {n} | {t_d:.2f} | "
                      f"refused: {err[:60]} | |", flush=True)
    finally:
        stop.set()
        for h in hogs:
            h.join()


if __name__ == "__main__":
    main()
