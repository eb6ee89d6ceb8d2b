"""Ripe and unripe arrays of one detection frame, paired by their stamps, whatever their order.

A detector sends a frame as two arrays (``fruits/ripe``, ``fruits/unripe``) of one stamp. Keeping
only the latest array of each kind loses frames as soon as two detectors' arrays interleave
(ripe A, ripe B, unripe A, unripe B pairs nothing but B, and then only by luck), and which
detector's frame is taken first then depends on the order the executor serves its queues in. A
:class:`FramePairer` keeps the last few arrays of each kind and pairs each with its partner of
the same stamp (within ``tolerance``) when it comes.
"""

from __future__ import annotations

from typing import Generic, TypeVar

Item = TypeVar('Item')

KINDS = ('ripe', 'unripe')


class FramePairer(Generic[Item]):
    """Pairs ripe and unripe arrays by stamp.

    Parameters
    ----------
    tolerance : float
        Largest stamp difference (s) of a pair; 0: equal stamps only.
    keep : int
        Arrays of each kind kept unpaired (the newest); an older one's partner is not waited for.

    A pair is given once. When one is, the unpaired arrays older than it are dropped: their
    frames are older than one already taken. Stamps that go back (a simulation reset) pair as any
    others do.
    """

    def __init__(self, tolerance: float = 0.0, keep: int = 8) -> None:
        if not tolerance >= 0.0:
            raise ValueError(f'tolerance must be >= 0, got {tolerance}')
        if keep < 1:
            raise ValueError(f'keep must be >= 1, got {keep}')
        self.tolerance, self.keep = float(tolerance), int(keep)
        self._pending: dict[str, list[tuple[float, Item]]] = {kind: [] for kind in KINDS}

    def add(self, kind: str, stamp: float, item: Item) -> tuple[Item, Item] | None:
        """Take one array of ``kind`` stamped ``stamp`` (s); return (ripe, unripe) if it pairs."""
        if kind not in KINDS:
            raise ValueError(f'kind must be one of {KINDS}, got {kind!r}')
        other = KINDS[1 - KINDS.index(kind)]
        candidates = [(abs(s - stamp), i) for i, (s, _) in enumerate(self._pending[other])
                      if abs(s - stamp) <= self.tolerance]
        if not candidates:
            pending = self._pending[kind]
            pending.append((stamp, item))
            del pending[:-self.keep]
            return None
        _, index = min(candidates)
        partner_stamp, partner = self._pending[other].pop(index)
        newest = max(stamp, partner_stamp)
        for k in KINDS:     # what is older than this frame will not be taken
            self._pending[k] = [(s, i) for s, i in self._pending[k] if s > newest]
        return (item, partner) if kind == 'ripe' else (partner, item)
