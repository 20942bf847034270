"""The benchmark-grade specification of issue 5 on a design (default: the built-in GIPSA
example), measured in simulation and printed as a table; asserts nothing.

For one, two and three simultaneous tones across 50-95 Hz, constant and with step changes of
frequency (tone sets beyond the design's own tones): every tone suppressed by >= 40 dB in the
PSD, amplification elsewhere <= 6 / 7 / 9 dB, steady state within 2 s of a change (the
response time of docs/simulation.md); and the adaptive loop on true plants whose modal
frequencies are 10 % below and above the model's.

    python benchmarks/bench_gipsa_spec.py [DESIGN] [--segment-seconds S] [--precision P]
"""
import argparse
import copy
from concurrent.futures import ProcessPoolExecutor

from ykgen import design as D, simulate as S

ONE = [[50.0], [62.0], [75.0], [88.0], [95.0]]
TWO = [[50.0, 70.0], [60.0, 80.0], [75.0, 95.0], [55.0, 60.0]]
THREE = [[50.0, 70.0, 90.0], [55.0, 65.0, 85.0], [60.0, 75.0, 95.0]]
STEPS = [[[50.0], [70.0], [95.0]], [[55.0, 80.0], [60.0, 90.0]], [[50.0, 65.0, 80.0], [60.0, 75.0, 95.0]]]
AMPLIFICATION_LIMIT_DB = {1: 6.0, 2: 7.0, 3: 9.0}
SUPPRESSION_DB = 40.0
RESPONSE_S = 2.0
SHIFTS = (0.9, 1.1)


def _run(args):
    spec, segments, segment_s, precision, shift = args
    d = D.load_design(spec)
    sc = copy.copy(S.scenario(d, "case1"))
    sc.name, sc.segments, sc.segment_s = "spec", segments, segment_s
    sc.settle_s = min(3.0, segment_s / 2)
    sc.plant_frequency_scale = shift
    return segments, shift, S.run(d, sc, precision).metrics["segments"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="gipsa")
    ap.add_argument("--segment-seconds", type=float, default=6.0)
    ap.add_argument("--precision", default="float32", choices=("float32", "float64"))
    a = ap.parse_args(argv)
    jobs = [(a.design, [t], a.segment_seconds, a.precision, 1.0) for t in ONE + TWO + THREE]
    jobs += [(a.design, st, a.segment_seconds, a.precision, 1.0) for st in STEPS]
    jobs += [(a.design, st, a.segment_seconds, a.precision, s) for st in STEPS[1:2] for s in SHIFTS]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(_run, jobs))
    print(f"design {a.design}, {a.precision}, {a.segment_seconds:g} s a segment; limits: tones >= "
          f"{SUPPRESSION_DB:g} dB, amplification <= 6 / 7 / 9 dB (1 / 2 / 3 tones), response <= {RESPONSE_S:g} s")
    print("| tones (Hz) | plant | min tone suppression | max amplification | response | meets |")
    print("|---|---|---|---|---|---|")
    met = total = 0
    for segments, shift, segs in results:
        for i, (tones, m) in enumerate(zip(segments, segs)):
            ok = (m["min_tone_suppression_db"] >= SUPPRESSION_DB
                  and m["max_amplification_db"] <= AMPLIFICATION_LIMIT_DB[len(tones)]
                  and m["response_time_s"] <= RESPONSE_S)
            met += ok
            total += 1
            step = " (after a step)" if i else ""
            print(f"| {', '.join(f'{t:g}' for t in tones)}{step} | x{shift:g} | {m['min_tone_suppression_db']:.1f} dB | "
                  f"{m['max_amplification_db']:.1f} dB at {m['max_amplification_hz']:.0f} Hz | {m['response_time_s']:.3f} s | "
                  f"{'yes' if ok else 'no'} |")
    print(f"{met} of {total} segments meet every limit")


if __name__ == "__main__":
    main()
