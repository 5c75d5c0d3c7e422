"""Tests of takegaki_control.law.crank_pairing: a state with the crank reading of its stamp."""

from takegaki_control.law.crank_pairing import CrankPairing, READINGS_KEPT

MS = 1_000_000


def test_lockstep_holds_a_state_until_the_reading_of_its_stamp_then_releases_it():
    """Lock-step: a state before its reading is held; a stale reading does not release it."""
    pairing = CrankPairing(lockstep=True)
    assert pairing.add(0, {'crank': 0.0}) is None
    assert pairing.hold(0, 'state 0') == (False, None)  # its reading is here
    assert pairing.reading_for(0) == {'crank': 0.0}
    assert pairing.hold(50 * MS, 'state 1') == (True, None)  # the bridge's old order
    assert pairing.reading_for(50 * MS) is None  # never the stale crank(0)
    assert pairing.add(50 * MS, {'crank': 0.1}) == 'state 1'
    assert pairing.reading_for(50 * MS) == {'crank': 0.1}
    assert pairing.held_stamp_ns is None
    assert pairing.mismatches_total == 0


def test_lockstep_a_reading_ahead_waits_for_its_state_and_old_ones_are_dropped():
    """Lock-step: readings are kept by stamp for their later state; older ones are pruned."""
    pairing = CrankPairing(lockstep=True)
    pairing.add(50 * MS, {'crank': 0.1})
    pairing.add(100 * MS, {'crank': 0.2})
    assert pairing.reading_for(50 * MS) == {'crank': 0.1}
    assert pairing.reading_for(100 * MS) == {'crank': 0.2}
    assert pairing.reading_for(50 * MS) is None  # pruned once a later state stepped
    for k in range(READINGS_KEPT + 5):
        pairing.add(k * MS + 200 * MS, {'crank': float(k)})
    assert pairing.reading_for(200 * MS) is None  # beyond READINGS_KEPT
    assert pairing.reading_for(200 * MS + (READINGS_KEPT + 4) * MS) == {
        'crank': float(READINGS_KEPT + 4)}


def test_lockstep_a_newer_state_supersedes_a_held_one():
    """Lock-step: a held state whose reading never came is given back when the next is held."""
    pairing = CrankPairing(lockstep=True)
    assert pairing.hold(0, 'state 0') == (True, None)
    assert pairing.hold(50 * MS, 'state 1') == (True, 'state 0')
    assert pairing.add(0, {'crank': 0.0}) is None  # too late for the dropped state
    assert pairing.add(50 * MS, {'crank': 0.1}) == 'state 1'


def test_realtime_uses_the_latest_reading_and_counts_a_stamp_mismatch():
    """Real time: never holds; the latest reading is used, another stamp counted."""
    pairing = CrankPairing(lockstep=False)
    assert pairing.reading_for(0) is None
    pairing.add(0, {'crank': 0.0})
    assert pairing.hold(50 * MS, 'state 1') == (False, None)
    assert pairing.reading_for(50 * MS) == {'crank': 0.0}
    assert pairing.mismatches_total == 1
    pairing.add(50 * MS, {'crank': 0.1})
    assert pairing.reading_for(50 * MS) == {'crank': 0.1}
    assert pairing.mismatches_total == 1


def test_an_unstamped_reading_pairs_with_any_state():
    """A reading without a stamp (None) steps any state in both modes, no mismatch."""
    for lockstep in (True, False):
        pairing = CrankPairing(lockstep=lockstep)
        pairing.add(None, {'crank': 0.7})
        assert pairing.hold(50 * MS, 'state') == (False, None)
        assert pairing.reading_for(50 * MS) == {'crank': 0.7}
        assert pairing.mismatches_total == 0
