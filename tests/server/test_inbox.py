"""``server.inbox.Inbox``: bounded per sender, fair between senders, every drop counted."""

from __future__ import annotations

import threading

from hsoc.server.inbox import (
    MAX_COMMAND_BYTES,
    MAX_CONTROL_KEYS,
    MAX_ESTOPS,
    MAX_QUEUED_BYTES,
    MAX_SENDERS,
    PER_SENDER,
    Inbox,
)


def _drain(box: Inbox, skip: str | None = None) -> list[tuple[str, object]]:
    out = []
    while (got := box.take(skip)) is not None:
        out.append((got[0], got[2]))
    return out


def test_the_holder_finds_a_place_when_others_fill_the_tables() -> None:
    box = Inbox()
    for i in range(MAX_SENDERS):
        box.put(f"s{i}", "cmd", i, MAX_COMMAND_BYTES)
    assert not box.put("stranger", "cmd", 0)
    assert box.put("holder", "cmd", "VEL", 100, keep="holder")


def test_the_bytes_queued_are_bounded() -> None:
    box = Inbox()
    kept = sum(box.put(f"s{i % MAX_SENDERS}", "cmd", i, MAX_COMMAND_BYTES) for i in range(2000))
    assert kept * MAX_COMMAND_BYTES <= MAX_QUEUED_BYTES < (kept + 1) * MAX_COMMAND_BYTES
    assert box.dropped == 2000 - kept


def test_control_changes_and_messages_come_out_in_arrival_order() -> None:
    box = Inbox()
    box.put_control("k/a", False)  # a holder vanishes ...
    box.put("b", "cmd", "OPEN")  # ... then another asks for control
    box.put_control("k/c", True)
    got = box.take()
    assert got is not None and got[2] == "OPEN"
    assert box.take_control(before=got[3]) == [("k/a", False)]  # the vanish first
    assert box.take_control() == [("k/c", True)]


def test_a_flooding_sender_is_cut_at_its_bound_and_the_others_still_get_in() -> None:
    box = Inbox()
    kept = sum(box.put("evil", "cmd", i) for i in range(10 * PER_SENDER))
    assert kept == PER_SENDER and box.dropped == 9 * PER_SENDER
    assert box.put("holder", "cmd", "VEL")
    taken = _drain(box)
    # the holder's command comes second, not after the flood
    assert taken[1] == ("holder", "VEL")
    assert [p for s, p in taken if s == "evil"] == list(range(PER_SENDER))  # in order


def test_senders_take_turns_one_message_each() -> None:
    box = Inbox()
    for i in range(3):
        box.put("a", "cmd", f"a{i}")
    for i in range(2):
        box.put("b", "cmd", f"b{i}")
    assert [p for _, p in _drain(box)] == ["a0", "b0", "a1", "b1", "a2"]


def test_the_sender_table_is_bounded() -> None:
    box = Inbox()
    for i in range(MAX_SENDERS):
        assert box.put(f"s{i}", "cmd", i)
    assert not box.put("one-more", "cmd", 0)
    assert box.dropped == 1 and box.queued() == MAX_SENDERS
    box.take()
    assert box.put("one-more", "cmd", 0)  # a sender whose queue emptied frees its place


def test_an_oversized_payload_is_counted_and_never_queued() -> None:
    box = Inbox()
    assert not box.put("evil", "cmd", None, MAX_COMMAND_BYTES + 1)
    assert box.put("ok", "cmd", b"x", MAX_COMMAND_BYTES)
    assert box.oversize == 1 and box.queued() == 1


def test_a_skipped_sender_keeps_its_messages_queued_in_order() -> None:
    box = Inbox()
    box.put("holder", "cmd", 1)
    box.put("holder", "cmd", 2)
    box.put("other", "cmd", "E_STOP")
    assert _drain(box, skip="holder") == [("other", "E_STOP")]
    assert box.queued() == 2
    assert not box.wait(0)  # nothing to take now: a loop waits instead of spinning
    box.poke()  # the holder's steps are done
    assert box.wait(0)
    assert _drain(box) == [("holder", 1), ("holder", 2)]
    assert not box.wait(0)


def test_control_changes_keep_the_last_state_of_each_token_and_never_drop_the_holders() -> None:
    box = Inbox()
    box.put_control("k/a", True)
    box.put_control("k/a", False)
    box.put_control("k/b", True)
    assert box.take_control() == [("k/a", False), ("k/b", True)]
    for i in range(MAX_CONTROL_KEYS + 10):
        box.put_control(f"k/x{i}", True)
    assert box.control_dropped == 10
    box.put_control("k/holder", False, keep="k/holder")  # the table is full, and still kept
    changes = dict(box.take_control())
    assert changes["k/holder"] is False and len(changes) == MAX_CONTROL_KEYS + 1


def test_puts_from_many_threads_lose_nothing_within_the_bounds() -> None:
    box = Inbox()
    n = PER_SENDER

    def sender(name: str) -> None:
        for i in range(n):
            box.put(name, "cmd", i)

    threads = [threading.Thread(target=sender, args=(f"t{k}",)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    taken = _drain(box)
    assert len(taken) == 8 * n and box.dropped == 0
    for k in range(8):
        assert [p for s, p in taken if s == f"t{k}"] == list(range(n))


def test_a_put_wakes_the_shared_event_of_a_multi_robot_loop() -> None:
    wake = threading.Event()
    box = Inbox(wake)
    assert not box.wait(0)
    box.put("a", "cmd", 1)
    assert wake.is_set() and box.wait(0)


def test_an_e_stop_noted_while_the_loop_works_keeps_it_awake() -> None:
    """An E-stop that arrived while the loop handled a command was left waiting: the loop's
    last take_control() cleared the ready flag, and its next wait() slept past the E-stop."""
    box = Inbox()
    box.put("a", "cmd", b"x", 1)
    assert box.wait(0.0)
    box.take()
    box.put_estop("web.bob")  # while "a"'s command is handled
    box.take_control()
    assert box.wait(0.0), "the E-stop did not keep the loop awake"
    assert box.take_estops() == ["web.bob"] and box.take_estops() == []


def test_e_stops_are_kept_whoever_else_fills_the_inbox() -> None:
    box = Inbox()
    for i in range(MAX_SENDERS + 10):
        box.put(f"s{i}", "cmd", b"x", 1)
    for i in range(MAX_ESTOPS + 5):
        box.put_estop(f"e{i}")
    got = box.take_estops()
    assert got[:MAX_ESTOPS] == [f"e{i}" for i in range(MAX_ESTOPS)] and got[MAX_ESTOPS:] == ["?"]
