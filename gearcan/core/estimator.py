"""The estimator interface shared by every gear identification method (paper observer, ratio baseline, ...).

An estimator is a small stateful object. ``step`` is the streaming form (the daemon calls it once per tick with the
sample-and-held inputs); ``run`` is the batch form over a whole recording on the same grid, and must give the same
estimates as calling ``reset`` then ``step`` on every row. Neither ever raises on bad data: bad samples give
estimates whose validity says why.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from .types import BatchEstimate, Estimate, Inputs


@runtime_checkable
class Estimator(Protocol):
    """Streaming and batch gear identification on samples taken every ``period_s``."""

    name: str
    period_s: float
    gears: tuple[int, ...]

    def reset(self) -> None:
        """Forget all state (as after construction)."""

    def step(
        self,
        t_s: float,
        omega_e_rad_s: float,
        omega_w_rad_s: float,
        T_e_Nm: float = float("nan"),
        clutch_pressed: float = float("nan"),
        reverse: float = float("nan"),
    ) -> Estimate:
        """Process one sample (timestamps from the data, never the wall clock); O(1), never raises.

        ``clutch_pressed`` (1 pressed, 0 released) and ``reverse`` (1 moving backwards / reverse light on, 0 forwards)
        are the plant's optional discrete outputs psi; NaN when unknown.
        """

    def run(self, inputs: Inputs) -> BatchEstimate:
        """Process a whole recording at once (vectorised); equal to ``reset`` + ``step`` on every row."""
