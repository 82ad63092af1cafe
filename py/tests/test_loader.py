"""carp.Cache / Cache.loader against independent references: the Rust loader's own batches
written as .npy by the native module (no NumPy involved there), the shard files read with
pyarrow, the manifest read as JSON, and the carp CLI's error messages."""

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.ipc
import pytest

import carp
from carp import _carp
from conftest import run_carp

FLOAT_DTYPES = {"anchor": np.float64}
INT_KEYS = {"mode_lat", "mode_lon", "mode", "knn_agents", "knn_map"}


def manifest_of(cache):
    with open(Path(cache) / "manifest.json", encoding="utf-8") as f:
        return json.load(f)


def shard_tokens(cache):
    """[(log ordinal, [tokens in row order])] per shard in manifest order, read with pyarrow."""
    out = []
    for sh in manifest_of(cache)["shards"]:
        with pa.memory_map(str(Path(cache) / sh["file"]), "r") as src:
            t = pa.ipc.open_file(src).read_all()
        out.append((sh["log_ordinal"], t.column("token").to_pylist()))
    return out


def expected_shapes(cfg, b):
    """Shapes written out from the Batch field docs (cache/src/batch.rs), D_a = 10, D_m = 9."""
    h1, t, t10 = cfg["history_frames"], cfg["future_steps"], cfg["future_eval_steps"]
    n, s = cfg["num_agents"], cfg["num_static"]
    m, p, np_ = cfg["num_map_lanes"], cfg["num_map_polygons"], cfg["points_per_element"]
    lr, r, ka, km = cfg["num_routes"], cfg["route_points"], cfg["knn_agents"], cfg["knn_map"]
    return {
        "anchor": (b, 3), "ego_history": (b, h1, 10), "ego_history_mask": (b, h1),
        "ego_future": (b, t, 3), "ego_future_mask": (b, t),
        "ego_future_eval": (b, t10, 3), "ego_future_eval_mask": (b, t10),
        "agents": (b, n, h1, 10), "agents_mask": (b, n, h1),
        "agents_future": (b, n, t, 3), "agents_future_mask": (b, n, t),
        "static_objects": (b, s, 10), "static_mask": (b, s),
        "map_lanes": (b, m, 3 * np_, 9), "map_lanes_mask": (b, m),
        "map_polygons": (b, p, np_, 9), "map_polygons_mask": (b, p),
        "routes": (b, lr, r, 9), "routes_point_mask": (b, lr, r), "routes_mask": (b, lr),
        "mode_lat": (b,), "mode_lon": (b,), "mode": (b,),
        "knn_agents": (b, t, ka), "knn_agents_mask": (b, t, ka),
        "knn_map": (b, t, km), "knn_map_mask": (b, t, km),
    }


def expected_dtype(key):
    if key.endswith("_mask"):
        return np.bool_
    if key in INT_KEYS:
        return np.int64
    return FLOAT_DTYPES.get(key, np.float32)


def tokens_of(loader):
    return [t for b in loader for t in b["tokens"]]


@pytest.fixture(scope="module")
def cache(cache_dir):
    return carp.Cache(cache_dir)


def test_cache_properties_match_the_manifest(cache, cache_dir):
    m = manifest_of(cache_dir)
    assert cache.samples == m["samples"] == sum(s["rows"] for s in m["shards"])
    assert cache.samples == sum(len(t) for _, t in shard_tokens(cache_dir))
    assert cache.feature_config == m["feature_config"]
    assert [lg["log_name"] for lg in cache.logs] == [lg["log_name"] for lg in m["logs"]]
    assert len(cache.logs) == 5
    assert cache.verify()["problems"] == []
    assert carp.batch_shapes(cache.feature_config, 3) == expected_shapes(cache.feature_config, 3)


@pytest.mark.parametrize(
    "batch_size,seed,shuffle,drop_last,epoch",
    [(7, 0, True, False, 0), (16, 5, True, True, 1), (10, 0, False, False, 0)],
)
def test_batches_equal_the_rust_loader_bit_for_bit(
    cache, cache_dir, tmp_path, batch_size, seed, shuffle, drop_last, epoch
):
    n = _carp.dump_reference_batches(
        str(cache_dir), str(tmp_path), batch_size, seed, shuffle, drop_last, epoch
    )
    got = list(
        cache.loader(
            batch_size, shuffle=shuffle, seed=seed, split="all", drop_last=drop_last,
            epochs=1, start_epoch=epoch,
        )
    )
    assert len(got) == n > 1
    cfg = cache.feature_config
    for i, b in enumerate(got):
        ref = tmp_path / f"batch-{i:04}"
        assert set(b) == set(carp.BATCH_KEYS)
        assert b["tokens"] == (ref / "tokens.txt").read_text().split()
        assert b["locations"] == (ref / "locations.txt").read_text().split()
        size = len(b["tokens"])
        assert size == batch_size or (i == n - 1 and not drop_last)
        shapes = expected_shapes(cfg, size)
        for key in carp.BATCH_KEYS[2:]:
            want = np.load(ref / f"{key}.npy")
            arr = b[key]
            assert arr.dtype == expected_dtype(key) == want.dtype, key
            assert arr.shape == shapes[key] == want.shape, key
            assert arr.flags["C_CONTIGUOUS"] and arr.flags["WRITEABLE"], key
            assert arr.tobytes() == want.tobytes(), f"batch {i} key {key}"
    # Not a trivially empty comparison: the data has valid agents, lanes and routes.
    assert any(b["agents_mask"].any() for b in got)
    assert any(b["map_lanes_mask"].any() and b["routes_mask"].any() for b in got)


def test_splits_follow_carp_train(cache, cache_dir):
    per_shard = shard_tokens(cache_dir)
    val = [t for o, toks in per_shard if o % 4 == 3 for t in toks]
    train = [t for o, toks in per_shard if o % 4 != 3 for t in toks]
    everything = [t for _, toks in per_shard for t in toks]
    assert val and train
    # Unshuffled: manifest order (log ordinal, chunk, row).
    assert tokens_of(cache.loader(8, shuffle=False, split="val", epochs=1)) == val
    assert tokens_of(cache.loader(8, shuffle=False, split="train", epochs=1)) == train
    assert tokens_of(cache.loader(8, shuffle=False, split="all", epochs=1)) == everything
    assert cache.split_samples("val") == len(val)
    assert cache.split_samples("train") == len(train)
    # val_every = 2: ordinals 1 and 3 are validation.
    val2 = [t for o, toks in per_shard if o % 2 == 1 for t in toks]
    assert tokens_of(cache.loader(8, shuffle=False, split="val", epochs=1, val_every=2)) == val2
    # val_every < 2 holds nothing out, as `carp train --val-every 1`.
    assert tokens_of(cache.loader(8, shuffle=False, split="val", epochs=1, val_every=1)) == everything
    assert [cache.split_of(lg["ordinal"]) for lg in cache.logs] == [
        "train", "train", "train", "val", "train"
    ]
    with pytest.raises(carp.CacheError, match="validation split is empty"):
        cache.loader(8, split="val", val_every=6)
    with pytest.raises(ValueError, match="split must be"):
        cache.loader(8, split="test")


def test_shuffling_is_seeded_per_epoch(cache):
    train = sorted(tokens_of(cache.loader(8, shuffle=False, epochs=1)))
    a = tokens_of(cache.loader(8, seed=1, epochs=1))
    assert sorted(a) == train and len(set(a)) == len(a)
    assert a == tokens_of(cache.loader(8, seed=1, epochs=1, prefetch=1))
    assert a != tokens_of(cache.loader(8, seed=2, epochs=1))
    assert a != sorted(a)
    e1 = tokens_of(cache.loader(8, seed=1, epochs=1, start_epoch=1))
    assert sorted(e1) == train and e1 != a
    # epochs=2 is epoch 0 then epoch 1; len() counts the batches.
    two = cache.loader(8, seed=1, epochs=2)
    assert len(two) == 2 * two.batches_per_epoch
    assert tokens_of(two) == a + e1
    # Endless: epochs go on, 0, 1, 2, ... (len() undefined).
    endless = cache.loader(8, seed=1)
    with pytest.raises(TypeError):
        len(endless)
    k = endless.batches_per_epoch
    first = [t for b in itertools.islice(endless, 2 * k + 1) for t in b["tokens"]]
    assert endless.epoch == 2
    assert first[: len(a) + len(e1)] == a + e1
    # drop_last: only full batches; the dropped tail is the last len % 8 samples.
    full = list(cache.loader(8, seed=1, epochs=1, drop_last=True))
    assert all(len(b["tokens"]) == 8 for b in full)
    assert [t for b in full for t in b["tokens"]] == a[: len(a) // 8 * 8]


@pytest.mark.parametrize("drop_last", [False, True])
def test_parts_cover_each_sample_once(cache, drop_last):
    whole = list(cache.loader(5, seed=3, split="all", epochs=1))
    seq = [t for b in whole for t in b["tokens"]]
    rows = {t: (bi, r) for bi, b in enumerate(whole) for r, t in enumerate(b["tokens"])}
    count = 3
    keep = len(seq) // count * count if drop_last else len(seq)
    sizes = []
    for i in range(count):
        it = cache.loader(5, seed=3, split="all", epochs=1, drop_last=drop_last, part=(i, count))
        batches = list(it)
        got = [t for b in batches for t in b["tokens"]]
        want = seq[i:keep:count]
        if drop_last:
            want = want[: len(want) // 5 * 5]
        assert got == want
        assert len(batches) == it.batches_per_epoch
        assert len(got) == it.samples_per_epoch
        sizes.append(len(batches))
        # Per-sample tensors equal the whole-epoch batch rows of the same token.
        for b in batches[:2]:
            for r, t in enumerate(b["tokens"]):
                wb, wr = rows[t]
                for key in ("agents", "map_lanes", "routes_point_mask", "knn_map", "anchor"):
                    assert b[key][r].tobytes() == whole[wb][key][wr].tobytes()
    if drop_last:
        assert len(set(sizes)) == 1
    with pytest.raises(ValueError):
        cache.loader(5, part=(3, 3))


def test_empty_part_ends(cache):
    n = cache.split_samples("all")
    it = cache.loader(4, split="all", part=(n, n + 1))  # more parts than samples: part n is empty
    assert list(itertools.islice(it, 3)) == []


def cli_error(*args):
    r = run_carp(*args, check=False)
    assert r.returncode != 0
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: "), r.stderr
    return line[len("error: "):]


def test_missing_cache_raises_the_cli_error(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(carp.DamagedCacheError) as e:
        carp.Cache(missing)
    assert str(e.value) == cli_error("render", missing, "-o", tmp_path / "x.png")
    assert "manifest.json" in str(e.value)


def test_stale_cache_raises_the_cli_error(cache_copy, tmp_path):
    m = manifest_of(cache_copy)
    m["code_version"] += 1
    (cache_copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(carp.StaleCacheError) as e:
        carp.Cache(cache_copy)
    assert isinstance(e.value, carp.CacheError)
    assert "stale" in str(e.value) and "code_version" in str(e.value)
    assert str(e.value) == cli_error("render", cache_copy, "-o", tmp_path / "x.png")


def test_damaged_shard_raises_the_cli_error(cache_copy, tmp_path):
    m = manifest_of(cache_copy)
    shard = cache_copy / m["shards"][1]["file"]
    size = os.path.getsize(shard)
    with open(shard, "r+b") as f:
        f.truncate(size - 100)
    c = carp.Cache(cache_copy)  # opening reads the manifest and map packs only
    with pytest.raises(carp.DamagedCacheError) as e:
        for _ in c.loader(8, shuffle=False, split="all", epochs=1):
            pass
    assert str(e.value) == f"{shard}: size {size - 100} differs from the manifest's {size}"
    assert str(e.value) == cli_error(
        "render", cache_copy, "--sample", "00", "-o", tmp_path / "x.png"
    )
    # verify(): the problems `carp verify --json` reports, and the CLI's summary line.
    r = run_carp("verify", cache_copy, "--json", check=False)
    cli = json.loads(r.stdout)
    assert r.returncode != 0 and cli["problems"]
    with pytest.raises(carp.DamagedCacheError) as v:
        c.verify()
    assert v.value.problems == cli["problems"]
    assert str(v.value).splitlines()[0] == cli_error("verify", cache_copy)
    assert c.verify(raise_on_damage=False)["problems"] == cli["problems"]


def test_import_carp_does_not_import_torch():
    code = "import sys, carp; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
