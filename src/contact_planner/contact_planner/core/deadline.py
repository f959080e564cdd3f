"""One request's time budget: when it ends, how much is left for the search, and the TIMEOUT error."""

from __future__ import annotations

import time

from contact_common.errors import ContactError


class Deadline:
    """A budget of ``budget_s`` seconds from now; ``reserve_s`` of it is kept back from the search.

    :meth:`check` raises ``TIMEOUT`` once the whole budget is spent; :meth:`search_left` is what a search
    may still use (the budget's end minus the reserve for post-processing; ≤ 0 when nothing is left).
    """

    def __init__(self, budget_s: float, reserve_s: float = 0.0) -> None:
        self.budget_s = budget_s
        self.reserve_s = reserve_s
        self.start = time.perf_counter()
        self.end = self.start + budget_s

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def search_left(self) -> float:
        return self.end - time.perf_counter() - self.reserve_s

    def check(self, stage: str) -> None:
        """``TIMEOUT`` naming ``stage`` (what was being done) when the budget has run out."""
        if time.perf_counter() > self.end:
            raise ContactError("TIMEOUT", f"the {self.budget_s:g} s budget ran out while {stage}")
