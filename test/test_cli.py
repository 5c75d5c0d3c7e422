"""Tests of takegaki_control.cli that need no ROS: the run summary."""

from takegaki_control.cli import _print_run_summary


def test_run_summary_prints_null_metrics_instead_of_failing(capsys, tmp_path):
    """A metric without a value (a NaN error after a dropped message) prints as null."""
    metrics = {
        'scenario': {'name': 'short'},
        'components': {'x': {'final_error': None, 'max_error': 0.25, 'rms_error': None}},
        'pass': {'passed': False, 'criteria': {
            'x.final_error': {'max': 0.001, 'value': None, 'passed': False}}},
    }
    assert _print_run_summary(metrics, str(tmp_path)) == 1
    printed = capsys.readouterr().out
    assert 'x: final error null, max error 0.25, rms null' in printed
    assert '[FAIL] x.final_error = None (max 0.001)' in printed
