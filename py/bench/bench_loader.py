#!/usr/bin/env python3
"""Throughput of the `carp` Python package on one cache, in one run: samples/s through the
Python iterator (`Cache.loader`, dicts of NumPy arrays), through the Rust loader alone
(`carp.bench_rust_loader`: the same loader threads, no Python objects), and through
`scripts/read_cache.py` (pure pyarrow, one sample at a time) for reference.

Each repeat times `--epochs` shuffled epochs of both loaders, alternating (epochs 1, 2, ...;
epoch 0 warms the page cache); the median of the repeats is printed with the ratio. read_cache.py is
timed as the marginal cost per sample: (t(K tokens) - t(1 token)) / (K - 1), so its process
start and imports are not counted against it.

Usage:
  python3 py/bench/bench_loader.py CACHE [--batch-size 64] [--repeats 5] [--json]
  python3 py/bench/bench_loader.py --make out/pybench [--logs 4 --minutes 2]   # builds the
      cache `carp bench` uses (synth -> ingest -> cache build) with $CARP_BIN, then measures it
Build the package in release mode first (pip install ./py, or maturin build --release).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import carp

REPO = Path(__file__).resolve().parents[2]


def make_cache(out, logs, minutes):
    carp_bin = os.environ.get("CARP_BIN") or str(
        Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release" / "carp"
    )
    cfg = REPO / "configs" / "cache" / "default.yaml"
    out = Path(out)
    if (out / "cache" / "manifest.json").exists():
        return out / "cache"
    steps = [
        ["synth", "--out", out / "synth", "--logs", logs, "--minutes", minutes, "--seed", "7"],
        ["ingest", "--data", out / "synth" / "data", "--maps", out / "synth" / "maps",
         "--out", out / "cache", "--config", cfg],
        ["cache", "build", "--index", out / "cache" / "index.arrow", "--config", cfg,
         "--out", out / "cache"],
    ]
    for s in steps:
        subprocess.run([carp_bin, *map(str, s)], check=True, stdout=subprocess.DEVNULL)
    return out / "cache"


def python_epochs(cache, batch_size, seed, epoch, k):
    t0 = time.perf_counter()
    n = 0
    for b in cache.loader(batch_size, seed=seed, split="all", epochs=k, start_epoch=epoch):
        n += b["agents"].shape[0]
    return n, time.perf_counter() - t0


def rust_epochs(path, batch_size, seed, epoch, k):
    n, s = 0, 0.0
    for e in range(epoch, epoch + k):
        dn, ds = carp.bench_rust_loader(path, batch_size, seed, True, e)
        n, s = n + dn, s + ds
    return n, s


def read_cache_rate(cache, tokens):
    script = REPO / "scripts" / "read_cache.py"

    def run(toks):
        args = [sys.executable, str(script), str(cache)]
        for t in toks:
            args += ["--token", t]
        t0 = time.perf_counter()
        subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0

    one = run(tokens[:1])
    many = run(tokens)
    return (len(tokens) - 1) / max(many - one, 1e-9), len(tokens)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache", nargs="?", help="cache directory")
    ap.add_argument("--make", help="build a benchmark cache in this folder first")
    ap.add_argument("--logs", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=3, help="epochs per timed run")
    ap.add_argument("--read-cache-samples", type=int, default=48)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    path = make_cache(a.make, a.logs, a.minutes) if a.make else a.cache
    if path is None:
        ap.error("give CACHE or --make DIR")
    cache = carp.Cache(path)
    bs = a.batch_size
    # Warm-up: epoch 0 through both (page cache, thread pools).
    carp.bench_rust_loader(path, bs, a.seed, True, 0)
    python_epochs(cache, bs, a.seed, 0, 1)
    rust, py = [], []
    for rep in range(a.repeats):
        e = 1 + rep * a.epochs
        n, s = rust_epochs(path, bs, a.seed, e, a.epochs)
        rust.append(n / s)
        n2, s2 = python_epochs(cache, bs, a.seed, e, a.epochs)
        assert n2 == n == cache.samples * a.epochs, (n, n2, cache.samples)
        py.append(n2 / s2)
    r_med, p_med = statistics.median(rust), statistics.median(py)
    tokens = [t for b in cache.loader(a.read_cache_samples, seed=1, split="all", epochs=1)
              for t in b["tokens"]][: a.read_cache_samples]
    rc, k = read_cache_rate(path, tokens)
    res = {
        "cache": str(path),
        "samples": cache.samples,
        "batch_size": bs,
        "repeats": a.repeats,
        "rust_loader_samples_per_s": r_med,
        "python_iterator_samples_per_s": p_med,
        "python_over_rust": p_med / r_med,
        "read_cache_py_samples_per_s": rc,
        "python_over_read_cache_py": p_med / rc,
        "rust_all": rust,
        "python_all": py,
        "cpus": os.cpu_count(),
    }
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"cache {path}: {cache.samples} samples, batch {bs}, shuffled, median of {a.repeats} runs of {a.epochs} epochs")
    print(f"  rust loader (no Python objects)   {r_med:12.0f} samples/s   "
          f"(runs: {', '.join(f'{x:.0f}' for x in rust)})")
    print(f"  python iterator (NumPy dicts)     {p_med:12.0f} samples/s   "
          f"(runs: {', '.join(f'{x:.0f}' for x in py)})")
    print(f"  scripts/read_cache.py             {rc:12.1f} samples/s   (marginal, {k} tokens)")
    print(f"  python / rust = {p_med / r_med:.2f}   (target >= 0.8)")
    print(f"  python / read_cache.py = {p_med / rc:.0f}x   (target >= 10x)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
