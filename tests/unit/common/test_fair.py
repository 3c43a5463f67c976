"""Fair shares: a flood from one client waits behind itself, and each client's queue is bounded."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.fair import FairQueue, share_of

pytestmark = pytest.mark.unit


def test_another_share_is_served_after_one_item_of_a_flood():
    turns: FairQueue[str] = FairQueue(per_share=1000)
    for k in range(1000):
        assert turns.push("flood", f"f{k}")
    turns.push("other", "mine")
    taken = [turns.pop(), turns.pop()]
    assert taken == ["f0", "mine"] and len(turns) == 999 and turns.waiting("flood") == 999


def test_a_full_share_refuses_and_others_still_queue():
    turns: FairQueue[int] = FairQueue(per_share=2)
    assert turns.push("a", 1) and turns.push("a", 2) and not turns.push("a", 3)
    assert turns.push("b", 4)
    assert [turns.pop() for _ in range(4)] == [1, 4, 2, None]
    with pytest.raises(ValueError, match="per_share"):
        FairQueue(per_share=0)


@given(st.lists(st.tuples(st.sampled_from("abcd"), st.integers()), max_size=60))
def test_every_item_comes_out_once_in_its_share_s_order(pushes):
    turns: FairQueue[tuple[str, int]] = FairQueue(per_share=100)
    for share, value in pushes:
        turns.push(share, (share, value))
    out = [turns.pop() for _ in range(len(pushes))]
    assert turns.pop() is None and sorted(out) == sorted(pushes)
    for share in "abcd":
        assert [v for s, v in out if s == share] == [v for s, v in pushes if s == share]


def test_a_share_s_name_in_messages_is_a_digest_of_the_client():
    assert share_of("chat-1a2b") == share_of("chat-1a2b") != share_of("chat-1a2c")
    assert "chat" not in share_of("chat-1a2b") and len(share_of("x" * 128)) == 16
