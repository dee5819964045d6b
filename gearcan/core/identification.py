"""The location identification logic D_O (paper sections 2 and 4; Fig. 5 is not in the text, so designed here).

The current location q~ is the state of a discrete-event system driven by the signatures r_i (i over the gears
1..n, R) and r_N = NOR(r_i). Transition table, evaluated in this order at every sample:

| # | current q~ | condition                               | next q~ | why                                         |
|---|------------|-----------------------------------------|---------|---------------------------------------------|
| 1 | any        | sample not evaluated (invalid, warm-up) | N       | nothing is known; never output a stale gear |
| 2 | any        | below the minimum speed                 | N       | every gear fits near standstill             |
| 3 | gear i     | r_i true (whatever the others)          | i       | keep a gear while its own signature holds   |
| 4 | any        | exactly one r_j true                    | j       | N -> j (paper), or i -> j when r_i fell     |
| 5 | any        | r_N true (no r_j true)                  | N       | gear i -> N when r_i goes false (paper)     |
| 6 | N          | several r_j true                        | N       | ambiguous: wait until one gear remains      |
| 7 | gear i     | several r_j true, r_i false             | N       | the gear left; the rest is ambiguous        |

Rows 3 and 6/7 are the only ones that depend on the past, which is what the batch form exploits.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .state import freeze
from .types import N

BoolArray = npt.NDArray[np.bool_]
Int8Array = npt.NDArray[np.int8]


class IdentificationLogic:
    """D_O over the gear locations ``gears`` (signature bit j <-> gears[j])."""

    def __init__(self, gears: tuple[int, ...]) -> None:
        self.gears = tuple(int(g) for g in gears)
        self._index = {g: j for j, g in enumerate(self.gears)}
        self._bits = np.array([1 << j for j in range(len(self.gears))], dtype=np.int64)
        freeze(self, "_bits")
        self.location = N

    def reset(self) -> None:
        self.location = N

    def mask(self, signatures: BoolArray) -> int:
        """Signatures as an int bitmask (bit j for gears[j])."""
        return int(self._bits @ signatures)

    def step_mask(self, mask: int, evaluated: bool = True, low_speed: bool = False) -> int:
        """One transition of the table from a signature bitmask; returns the new location."""
        if not evaluated or low_speed:  # rows 1, 2
            self.location = N
            return N
        cur = self.location
        if cur != N and (mask >> self._index[cur]) & 1:  # row 3
            return cur
        if mask and not mask & (mask - 1):  # row 4: exactly one bit
            self.location = self.gears[mask.bit_length() - 1]
        else:  # rows 5, 6, 7
            self.location = N
        return self.location

    def run(self, signatures: BoolArray, evaluated: BoolArray, low_speed: BoolArray) -> Int8Array:
        """Batch form of ``step_mask`` over (n, G) signatures, starting from q~ = N."""
        n, G = signatures.shape
        gears = np.asarray(self.gears, dtype=np.int8)
        count = signatures.sum(axis=1)
        ok = evaluated & ~low_speed
        unique_idx = np.argmax(signatures, axis=1)
        loc = np.where(ok & (count == 1), gears[unique_idx], np.int8(N)).astype(np.int8)
        ambiguous = ok & (count >= 2)
        if not ambiguous.any():
            return loc
        k = np.arange(n)
        # anchor: the location at the last determined sample before each ambiguous run (N before the first sample)
        last_det = np.maximum.accumulate(np.where(~ambiguous, k, -1))
        anchor = np.where(last_det >= 0, loc[np.maximum(last_det, 0)], np.int8(N))
        lookup = np.full(256, -1, dtype=np.int64)
        for j, g in enumerate(self.gears):
            lookup[g & 0xFF] = j
        aj = lookup[anchor.astype(np.int64) & 0xFF]
        holds = (aj >= 0) & signatures[k, np.maximum(aj, 0)]
        # within a run the anchor is kept only while its signature held at every sample since the run began
        fail = ambiguous & ~holds
        cum_fail = np.cumsum(fail)
        fail_before_run = cum_fail[np.maximum(last_det, 0)] * (last_det >= 0)
        kept = (cum_fail - fail_before_run) == 0
        loc = np.where(ambiguous, np.where(kept, anchor, np.int8(N)), loc).astype(np.int8)
        return loc
