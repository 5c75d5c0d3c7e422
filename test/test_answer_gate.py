"""Tests of takegaki_control.ros.answer_gate: lock-step answers held until a match."""

from takegaki_control.ros.answer_gate import AnswerGate


def test_lockstep_holds_the_answer_until_the_writer_is_matched():
    """Unmatched: held, polled until matched, then every answer goes out at once."""
    gate = AnswerGate(hold_until_matched=True)
    assert gate.answer(lambda: False) is False and gate.holding
    assert gate.poll(lambda: False) is False
    assert gate.poll(lambda: True) is True and gate.open and not gate.holding
    assert gate.poll(lambda: True) is False  # nothing held any more
    assert gate.answer(lambda: 1 / 0) is True  # open: the match is not asked again


def test_real_time_answers_go_out_at_once():
    """Without lock-step the gate is open from the start."""
    gate = AnswerGate(hold_until_matched=False)
    assert gate.answer(lambda: False) is True
