#!/usr/bin/env python3
"""The scaling tables of docs/performance.md from BM_VanDerPolLpvEmScaling's JSON output.

    lpv_benchmark --benchmark_filter=Scaling --benchmark_out=scaling.json \
        --benchmark_out_format=json
    benchmarks/scaling_table.py scaling.json

Prints one Markdown table against the horizon Np (m = 20) and one against the dictionary size
m (Np = 50), each with the exponent p of a least-squares fit time ≈ c·nᵖ on log–log axes, over all sizes
and over the two largest (where the leading term dominates).
"""
import json
import math
import sys


def fitted_exponent(sizes, times):
    xs = [math.log(n) for n in sizes]
    ys = [math.log(t) for t in times]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def table(rows, name):
    columns = [("step", "total_s"), ("per iteration", "total_per_iteration_s"),
               ("QP per iteration", "qp_per_iteration_s"),
               ("simulation per iteration", "sim_per_iteration_s")]
    print(f"| {name} | QPs per step | " + " | ".join(f"{c} (ms)" for c, _ in columns) + " |")
    print("|---:" * (2 + len(columns)) + "|")
    for n, r in rows:
        print(f"| {n} | {r['iterations']:.2f} | " +
              " | ".join(f"{1e3 * r[key]:.3f}" for _, key in columns) + " |")
    sizes = [n for n, _ in rows]
    print(f"| fitted exponent, all sizes | | " +
          " | ".join(f"{fitted_exponent(sizes, [r[key] for _, r in rows]):.2f}"
                     for _, key in columns) + " |")
    print(f"| fitted exponent, two largest | | " +
          " | ".join(f"{fitted_exponent(sizes[-2:], [r[key] for _, r in rows[-2:]]):.2f}"
                     for _, key in columns) + " |")
    print()


def main(path):
    by_np, by_m = [], []
    for b in json.load(open(path))["benchmarks"]:
        if not b["name"].startswith("BM_VanDerPolLpvEmScaling/") or "error_occurred" in b:
            continue
        horizon, m = (int(a) for a in b["name"].split("/")[1:3])
        if m == 20:
            by_np.append((horizon, b))
        if horizon == 50:  # (Np, m) = (50, 20) belongs to both tables
            by_m.append((m, b))
    table(sorted(by_np), "Np (m = 20)")
    table(sorted(by_m), "m (Np = 50)")


if __name__ == "__main__":
    main(sys.argv[1])
