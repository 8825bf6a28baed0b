"""Stamp pairing and the latest-frame slot (plain Python, no DDS)."""

from __future__ import annotations

import threading
import time

from moransac_ros.sync import LatestSlot, StampPairer


def test_exact_pairing_in_either_order() -> None:
    pairer: StampPairer[str, str] = StampPairer()
    assert pairer.add_first(100, 'c100') is None
    assert pairer.add_second(100, 'd100') == ('c100', 'd100')
    assert pairer.add_second(200, 'd200') is None
    assert pairer.add_first(201, 'c201') is None  # 1 ns off: not exact
    assert pairer.add_first(200, 'c200') == ('c200', 'd200')
    assert pairer.unpaired == 0  # c201 is newer than the pair and waits


def test_approximate_pairing_takes_the_nearest_and_drops_older() -> None:
    pairer: StampPairer[str, str] = StampPairer(tolerance_ns=10)
    pairer.add_first(100, 'c100')
    pairer.add_first(120, 'c120')
    pairer.add_first(128, 'c128')
    assert pairer.add_second(125, 'd125') == ('c128', 'd125')
    assert pairer.unpaired == 2  # c100 and c120 were older than the pair
    assert pairer.add_second(150, 'd150') is None
    assert pairer.add_first(161, 'c161') is None  # 11 ns > tolerance


def test_history_is_bounded() -> None:
    pairer: StampPairer[int, int] = StampPairer(history=3)
    for stamp in range(5):
        pairer.add_first(stamp, stamp)
    assert pairer.unpaired == 2
    assert pairer.add_second(0, 0) is None  # stamp 0 fell out
    assert pairer.add_second(4, 4) == (4, 4)


def test_latest_slot_replaces_and_counts_stale_items() -> None:
    slot: LatestSlot[int] = LatestSlot()
    assert slot.put(1) is False
    assert slot.put(2) is True
    assert slot.take(0.0) == 2 and slot.dropped == 1
    assert slot.take(0.01) is None


def test_latest_slot_take_waits_and_close_wakes() -> None:
    slot: LatestSlot[int] = LatestSlot()
    got = []
    worker = threading.Thread(target=lambda: got.append(slot.take(5.0)))
    worker.start()
    time.sleep(0.05)
    slot.put(7)
    worker.join(2.0)
    assert got == [7]
    worker = threading.Thread(target=lambda: got.append(slot.take(None)))
    worker.start()
    slot.close()
    worker.join(2.0)
    assert not worker.is_alive() and got == [7, None]
