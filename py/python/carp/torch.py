"""``CarpDataset``: a carp cache as a PyTorch ``IterableDataset`` (needs torch; ``import carp``
alone never imports it).

It yields whole batches (dicts of tensors, keys as ``carp.BATCH_KEYS``), so use it with
``DataLoader(ds, batch_size=None, num_workers=W)``. Each (DDP rank, DataLoader worker) pair
reads its own part of every epoch's draw sequence (``Cache.loader(part=...)``): the
``world_size * num_workers`` parts cover every sample of the split exactly once per epoch.
Call ``ds.set_epoch(e)`` before each epoch (as with ``DistributedSampler``) to reshuffle;
with ``persistent_workers=True`` the workers keep the epoch they started with.

For DDP pass ``drop_last=True`` (or rely on it being the default when the world size is > 1):
then every rank yields the same number of batches, which collective ops need.
"""

import torch
import torch.utils.data

from . import Cache


def _rank_world(rank, world_size):
    if rank is not None and world_size is not None:
        return int(rank), int(world_size)
    dist = torch.distributed
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


class CarpDataset(torch.utils.data.IterableDataset):
    """Batches of a carp cache split, sharded across DataLoader workers and DDP ranks.

    Arguments are those of ``carp.Cache.loader`` (one epoch per ``iter()``); ``rank`` and
    ``world_size`` default to ``torch.distributed``'s when it is initialized (else 0 and 1);
    ``drop_last`` defaults to ``world_size > 1``. ``tensors=False`` yields NumPy arrays.
    """

    def __init__(
        self,
        path,
        batch_size,
        shuffle=True,
        seed=0,
        split="train",
        drop_last=None,
        *,
        val_every=4,
        rank=None,
        world_size=None,
        prefetch=4,
        tensors=True,
    ):
        super().__init__()
        self.path = str(path)
        self.batch_size = batch_size
        self.shuffle = shuffle
        self.seed = seed
        self.split = split
        self.drop_last = drop_last
        self.val_every = val_every
        self.rank = rank
        self.world_size = world_size
        self.prefetch = prefetch
        self.tensors = tensors
        self.epoch = 0
        # Opened once here to fail early on a stale or damaged cache; workers reopen it.
        self._cache = Cache(self.path)

    def set_epoch(self, epoch):
        """Epoch of the next iteration (its shuffle is the Rust trainer's epoch ``epoch``)."""
        self.epoch = int(epoch)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cache"] = None  # native objects stay in the process that made them
        return state

    def _part(self):
        rank, world = _rank_world(self.rank, self.world_size)
        info = torch.utils.data.get_worker_info()
        wid, nw = (info.id, info.num_workers) if info is not None else (0, 1)
        return rank * nw + wid, world * nw, world

    def __iter__(self):
        index, count, world = self._part()
        drop_last = (world > 1) if self.drop_last is None else self.drop_last
        if self._cache is None:
            self._cache = Cache(self.path)
        it = self._cache.loader(
            self.batch_size,
            shuffle=self.shuffle,
            seed=self.seed,
            split=self.split,
            drop_last=drop_last,
            epochs=1,
            start_epoch=self.epoch,
            val_every=self.val_every,
            part=(index, count),
            prefetch=self.prefetch,
        )
        for batch in it:
            if self.tensors:
                batch = {
                    k: (v if isinstance(v, list) else torch.from_numpy(v))
                    for k, v in batch.items()
                }
            yield batch
