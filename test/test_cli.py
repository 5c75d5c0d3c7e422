"""Tests of takegaki_control.cli: the run summary, shipped names, the README's commands."""

import json
import os
import re
import shlex
import subprocess
import sys

from conftest import domain_range, ROOT
import pytest
from takegaki_control.cli import _print_run_summary, main
from takegaki_control.errors import ConfigError
from takegaki_control.ros.servo_parameters import model_from_parameters
from takegaki_control.runners.scenario import Scenario

README = os.path.join(ROOT, 'README.md')
VERDICTS = {'all checks that ran pass': 0, 'some checks do not pass (see above)': 1,
            'nothing was checked: every check was skipped (see the reasons above)': 1}
#: ROS_DOMAIN_IDs of the README's runs over ROS (one each, in README order).
README_DOMAINS = domain_range(__file__)
README_TIMEOUT_S = 600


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


def _bridge_urdf(name):
    from sim_bridge.bridge_config import BridgeConfig
    return BridgeConfig.from_parameters({'urdf_path': name}).urdf_path


def _scenario_urdf(name, base_dir):
    values = {'name': 'n', 'duration_s': 1.0, 'arm': {'urdf': name}, 'servo': {}}
    return Scenario.from_dict(values, base_dir=base_dir).urdf_path


# Every setting that takes a file: how it resolves a name, the field its error names,
# and the shipped directories it looks in.
FILE_SETTINGS = {
    'servo urdf_path': (lambda name, _: model_from_parameters({'urdf_path': name})[0],
                        'urdf_path', 'config/urdf'),
    'bridge urdf_path': (lambda name, _: _bridge_urdf(name), 'urdf_path', 'config/urdf'),
    'scenario arm.urdf': (_scenario_urdf, 'arm.urdf', 'config/urdf'),
}


@pytest.mark.parametrize('setting', sorted(FILE_SETTINGS))
def test_node_and_scenario_files_take_shipped_names(tmp_path, monkeypatch, setting):
    """The nodes' urdf_path and a scenario's arm.urdf find a shipped URDF by name, anywhere.

    A name that is neither a file nor shipped gets the one resolver's reason.
    """
    resolve, field, directory = FILE_SETTINGS[setting]
    monkeypatch.chdir(tmp_path)
    assert resolve('arm_6dof.urdf', str(tmp_path)) == os.path.join(ROOT, 'config', 'urdf',
                                                                   'arm_6dof.urdf')
    with pytest.raises(ConfigError) as error:
        resolve('no_such_arm.urdf', str(tmp_path))
    assert error.value.field == field
    assert error.value.reason == f'no such file, nor a file of that name shipped in {directory}'


# Each subcommand's file argument: a missing name, the field and reason it gets.
SUBCOMMAND_FILES = {
    'model': (['model', 'no_such_arm.urdf'], 'urdf',
              'no such file, nor a file of that name shipped in config/urdf'),
    'run': (['run', 'no_such.yaml', '--out', 'out'], 'scenario',
            'no such file, nor a file of that name shipped in config/scenarios'),
    'run inprocess': (['run', 'no_such.yaml', '--out', 'out', '--transport', 'inprocess'],
                      'scenario',
                      'no such file, nor a file of that name shipped in config/scenarios'),
    'check-gains': (['check-gains', 'no_such.yaml'], 'config', 'no such file, nor a file of '
                    'that name shipped in config/scenarios or config/params'),
    'analyze': (['analyze', 'no_such_bag'], 'bag', 'no such file or directory'),
}


@pytest.mark.parametrize('case', sorted(SUBCOMMAND_FILES))
def test_subcommand_files_are_resolved_alike(tmp_path, monkeypatch, capsys, case):
    """Every subcommand's file argument goes through the one resolver: same reason, exit 2."""
    arguments, field, reason = SUBCOMMAND_FILES[case]
    monkeypatch.chdir(tmp_path)
    assert main(arguments) == 2
    assert capsys.readouterr().err == (f'takegaki {arguments[0]}: {field}: {reason} '
                                       f'(got {arguments[1]!r})\n')


def test_check_gains_takes_shipped_names(tmp_path, monkeypatch, capsys):
    """`takegaki check-gains cacs_si.yaml` reads the shipped parameter file from anywhere."""
    monkeypatch.chdir(tmp_path)
    code = main(['check-gains', 'cacs_si.yaml', '--json'])
    result = json.loads(capsys.readouterr().out)
    assert code == (0 if result['passed'] else 1)
    assert result['model']['urdf'] == os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
    assert result['gains']['W'][0][0] == 30.0               # cacs_si.yaml's W


def readme_commands(text):
    """The ``takegaki ...`` commands README.md shows, in order.

    Lines of code blocks (fenced, or indented by 4 spaces) that start with
    ``takegaki ``, and inline code spans that are a ``takegaki`` command with
    arguments (``takegaki run`` alone names the subcommand; it is not a command).
    """
    commands, fenced = [], False
    for line in text.splitlines():
        if line.strip().startswith('```'):
            fenced = not fenced
        elif fenced or line.startswith(('    ', '\t')):
            if line.strip().startswith('takegaki '):
                commands.append(line.strip())
        else:
            commands.extend(span for span in re.findall(r'`(takegaki [^`]+)`', line)
                            if len(shlex.split(span)) > 2)
    return [shlex.split(command, comments=True) for command in commands]


def _readme_cases():
    with open(README, encoding='utf-8') as stream:
        commands = readme_commands(stream.read())
    domains = iter(README_DOMAINS)
    cases = []
    for words in commands:
        over_ros = words[1] == 'run' and 'inprocess' not in words
        domain = next(domains) if over_ros else None
        marks = [pytest.mark.ros] if over_ros else []
        cases.append(pytest.param(words, domain, marks=marks, id=' '.join(words)))
    return cases


@pytest.fixture(scope='module')
def readme_dir(tmp_path_factory):
    """One working directory for the README's commands, run in README order."""
    return tmp_path_factory.mktemp('readme')


def test_readme_shows_commands():
    """The README shows runs (both transports), check-gains and model (so the test below runs)."""
    with open(README, encoding='utf-8') as stream:
        shown = {tuple(words[1:2]) + (('inprocess',) if 'inprocess' in words else ())
                 for words in readme_commands(stream.read())}
    assert {('run',), ('run', 'inprocess'), ('check-gains',), ('model',)} <= shown


@pytest.mark.parametrize('words, domain', _readme_cases())
def test_readme_command_works(readme_dir, words, domain):
    """Every `takegaki ...` command the README shows runs as written, from a fresh directory.

    Shipped names are found from any directory; relative outputs land in a temporary
    one. Runs over ROS get a ROS_DOMAIN_ID of this file's range (`--domain-id`, which the
    README leaves to the default) and localhost discovery. Exit 0 (a run's pass criteria hold), and
    for check-gains the exit code of the verdict it prints.
    """
    arguments = list(words[1:])
    environment = dict(os.environ, PYTHONPATH=ROOT, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                       MPLBACKEND='Agg')
    if domain is not None:
        arguments += ['--domain-id', str(domain)]
        environment['ROS_DOMAIN_ID'] = str(domain)
    if '--out' in arguments:
        assert not os.path.isabs(arguments[arguments.index('--out') + 1])
    if arguments[0] == 'analyze' and not os.path.exists(readme_dir / arguments[1]):
        pytest.skip(f'{arguments[1]} comes from an earlier README command that did not run')
    result = subprocess.run([sys.executable, '-m', 'takegaki_control.cli'] + arguments,
                            cwd=str(readme_dir), env=environment, capture_output=True,
                            text=True, timeout=README_TIMEOUT_S)
    report = f'{" ".join(words)}\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}'
    assert 'Traceback' not in result.stderr, report
    if arguments[0] == 'check-gains':
        verdict = result.stdout.splitlines()[-1]
        assert verdict in VERDICTS, report
        assert result.returncode == VERDICTS[verdict], report
    else:
        assert result.returncode == 0, report
    if arguments[0] == 'run':
        out = arguments[arguments.index('--out') + 1]
        assert os.path.isfile(readme_dir / out / 'metrics.json'), report


@pytest.mark.parametrize('arguments, reason', [
    (['--realtime-priority', '50'], 'applies to --realtime runs over ROS only'),
    (['--realtime', '--transport', 'inprocess', '--realtime-priority', '10'],
     'applies to --realtime runs over ROS only'),
    (['--realtime', '--realtime-priority', '100'], 'expected 0-99'),
])
def test_a_bad_realtime_priority_is_refused_before_any_run(tmp_path, capsys, arguments, reason):
    """`--realtime-priority` outside a real-time ROS run, or outside 0-99: exit 2, naming it."""
    code = main(['run', 'fig6_5.yaml', '--out', str(tmp_path / 'out')] + arguments)
    assert code == 2
    err = capsys.readouterr().err
    assert '--realtime-priority' in err and reason in err
    assert not (tmp_path / 'out').exists()
