#!/usr/bin/env python3
"""Paired comparison of two planners' closed-loop scores on the same scenarios.

Usage: scripts/paired-cls.py A.csv[,A2.csv...] B.csv[,B2.csv...] [--column cls] [--resamples 10000] [--seed 0]

Each argument is one or more `carp eval closed-loop` per-scenario CSVs (comma-separated, e.g.
two held-out sets); scenarios are matched by (log_name, token). Prints the mean CLS of each, the
mean paired difference B - A, how many scenarios B scores better / worse / equal, and a
percentile bootstrap 95 % interval of the mean difference (scenarios resampled with
replacement). The interval excluding 0 is what "B beats A" means here. `--column ols` compares
the open-loop CSVs (`ols-<planner>.csv` of `--ols` / `--ols-only`) instead. Standard library only.
"""
import argparse
import csv
import random
import sys


def load(paths, column):
    """(log_name, token) -> `column` for every row of the comma-separated CSV paths."""
    scores = {}
    for path in paths.split(","):
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                key = (row["log_name"], row["token"])
                if key in scores:
                    sys.exit(f"paired-cls: {path}: scenario {key} appears twice")
                if column not in row:
                    sys.exit(f"paired-cls: {path}: no column {column!r}")
                scores[key] = float(row[column])
    return scores


def bootstrap(diffs, resamples, seed):
    """Percentile 95 % interval of the mean of `diffs` under resampling with replacement."""
    rng = random.Random(seed)
    n = len(diffs)
    means = sorted(sum(rng.choice(diffs) for _ in range(n)) / n for _ in range(resamples))
    return means[int(0.025 * resamples)], means[int(0.975 * resamples) - 1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--column", default="cls", help="score column (cls, or ols)")
    ap.add_argument("--resamples", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    a, b = load(args.a, args.column), load(args.b, args.column)
    keys = sorted(set(a) & set(b))
    if not keys:
        sys.exit("paired-cls: the two sides share no scenario")
    only = len(set(a) ^ set(b))
    diffs = [b[k] - a[k] for k in keys]
    n = len(keys)
    lo, hi = bootstrap(diffs, args.resamples, args.seed)
    mean_a = sum(a[k] for k in keys) / n
    mean_b = sum(b[k] for k in keys) / n
    better = sum(d > 1e-9 for d in diffs)
    worse = sum(d < -1e-9 for d in diffs)
    print(f"scenarios {n} (unmatched, left out: {only})")
    print(f"A {mean_a:.4f}  B {mean_b:.4f}  B - A {mean_b - mean_a:+.4f}")
    print(f"B better {better}, worse {worse}, equal {n - better - worse}")
    print(f"bootstrap 95 % interval of B - A: [{lo:+.4f}, {hi:+.4f}] ({args.resamples} resamples)")


if __name__ == "__main__":
    main()
