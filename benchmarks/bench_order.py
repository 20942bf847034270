"""How long ykgen takes to design and emit a regulator as the plant's order grows, on random
stable lightly damped plants (ykgen.plant.random_stable): the reason for the order bound
(ykgen.plant.MAX_ORDER). Prints one row per order; asserts nothing."""
import sys
import time

import control

from ykgen import design as D, emit
from ykgen.plant import MAX_ORDER, random_stable


def main(orders):
    print(f"| order | design (s) | render C (s) |   (the bound: order {MAX_ORDER})")
    print("|---|---|---|")
    for n in orders:
        g = random_stable(n, seed=n)
        G = control.ss(g.A, g.B.reshape(-1, 1), g.C.reshape(1, -1), 0.0, g.dt)
        t0 = time.perf_counter()
        try:
            d = D.from_model(G, overrides={"name": "bench", "youla.tones_hz": [60.0, 75.0, 90.0],
                                           "youla.filter_order": 2})
        except Exception as e:  # a random plant the design refuses: say so, go on
            print(f"| {n} | refused: {str(e)[:80]} | |")
            continue
        t1 = time.perf_counter()
        emit.render(d)
        t2 = time.perf_counter()
        print(f"| {n} | {t1 - t0:.2f} | {t2 - t1:.2f} |", flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [10, 30, 60, 90, 120])
