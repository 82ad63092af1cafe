"""carp.torch.CarpDataset with a real torch.utils.data.DataLoader (skipped without torch)."""

from collections import Counter

import pytest

import carp


torch = pytest.importorskip("torch")
from carp.torch import CarpDataset  # noqa: E402


def epoch_tokens(ds, num_workers):
    dl = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=num_workers)
    out = []
    for b in dl:
        assert isinstance(b["agents"], torch.Tensor) and b["agents"].dtype == torch.float32
        assert b["agents_mask"].dtype == torch.bool and b["mode"].dtype == torch.int64
        out.extend(b["tokens"])
    return out


def test_two_workers_cover_every_sample_once(cache_dir):
    cache = carp.Cache(cache_dir)
    want = sorted(t for b in cache.loader(16, shuffle=False, epochs=1) for t in b["tokens"])
    # Iterate in this process first, so a forked worker inherits a started decode pool.
    assert len(list(cache.loader(16, epochs=1))) > 0
    ds = CarpDataset(cache_dir, batch_size=8, seed=4)
    got = epoch_tokens(ds, 2)
    assert sorted(got) == want
    assert max(Counter(got).values()) == 1
    ds.set_epoch(1)
    again = epoch_tokens(ds, 2)
    assert sorted(again) == want and again != got
    # No workers: the same samples.
    assert sorted(epoch_tokens(ds, 0)) == want


def test_ranks_and_workers_shard_the_split(cache_dir):
    cache = carp.Cache(cache_dir)
    n = cache.split_samples("train")
    for drop_last in (False, True):
        seen = Counter()
        batches = []
        for rank in range(2):
            ds = CarpDataset(
                cache_dir, batch_size=4, seed=1, rank=rank, world_size=2, drop_last=drop_last
            )
            dl = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)
            bs = list(dl)
            batches.append(len(bs))
            seen.update(t for b in bs for t in b["tokens"])
        assert max(seen.values()) == 1
        if drop_last:
            # Equal batch counts per rank; at most (parts * batch) samples left out.
            assert batches[0] == batches[1]
            assert n - 4 * 4 < sum(seen.values()) <= n
        else:
            assert sum(seen.values()) == n


def test_dataset_pickles_without_native_state(cache_dir):
    import pickle

    ds = CarpDataset(cache_dir, batch_size=8, split="val", tensors=False)
    clone = pickle.loads(pickle.dumps(ds))
    a = [t for b in ds for t in b["tokens"]]
    assert a == [t for b in clone for t in b["tokens"]]
    assert len(a) == carp.Cache(cache_dir).split_samples("val")
