"""maglev_guideway.recent.RecentResults: the bounded memo of the set-up of repeated runs."""
from __future__ import annotations

import pytest

from maglev_guideway.recent import RecentResults


def test_a_kept_result_is_returned_without_building_it_again() -> None:
    memo: RecentResults[list[int]] = RecentResults(2)
    built: list[str] = []

    def build(key: str) -> list[int]:
        built.append(key)
        return [len(built)]
    first = memo.get("a", lambda: build("a"))
    assert memo.get("a", lambda: build("a")) is first and built == ["a"]
    memo.get("b", lambda: build("b"))
    memo.get("c", lambda: build("c"))            # drops "a", the oldest
    assert len(memo) == 2
    assert memo.get("a", lambda: build("a")) is not first and built == ["a", "b", "c", "a"]
    memo.clear()
    assert len(memo) == 0
    with pytest.raises(ValueError, match="size"):
        RecentResults(0)


def test_pinned_inputs_live_as_long_as_their_entry() -> None:
    """A key made of an object's id is safe: the entry keeps the object, so the id is not reused."""
    import gc
    import weakref

    class Model:
        pass
    memo: RecentResults[int] = RecentResults(1)
    model = Model()
    ref = weakref.ref(model)
    memo.get(id(model), lambda: 1, pins=(model,))
    del model
    gc.collect()
    assert ref() is not None
    memo.get("other", lambda: 2)                 # the entry goes, and the model with it
    gc.collect()
    assert ref() is None
