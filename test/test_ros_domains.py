"""Every ROS domain of the tests and of `takegaki run` is within 0-101, each file in its own.

Above about 101 the DDS ports of a domain fall into Linux's ephemeral port
range (and Fast DDS refuses domains above 232). The table is
``conftest.TEST_DOMAINS``, shown in CONTRIBUTING.md; the test sources are
scanned (``ast``) for every domain written as a number: a ``domain_id=`` or
``ROS_DOMAIN_ID=`` argument, an assignment to a name with ``domain`` in it,
an ``env['ROS_DOMAIN_ID']`` or ``{'ROS_DOMAIN_ID': ...}`` entry, the value
after ``'--domain-id'`` in a command line, and the domain column of a ``for``
loop or of ``pytest.mark.parametrize`` over tuples. No DDS is used here.
"""

import ast
import glob
import os
import re

from conftest import ROOT, TEST_DOMAINS
import pytest
from takegaki_control.runners.domains import DOMAIN_ID_POOL, DOMAIN_ID_RANGE

MAX_DOMAIN_ID = 101
TEST_DIR = os.path.join(ROOT, 'test')
#: Files that handle domains without owning any (helpers, the table, this scan).
NOT_OWNING = {'conftest.py', 'node_processes.py', 'test_ros_domains.py'}
_DOMAIN_KEYWORDS = {'domain_id', 'ROS_DOMAIN_ID'}


def _is_domain_name(node):
    name = node.id if isinstance(node, ast.Name) else getattr(node, 'attr', '')
    return 'domain' in name.lower()


def _numbers(node):
    """The integers written in ``node``: int literals, digit strings, both ends of a range()."""
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool):
            return []
        if isinstance(node.value, int):
            return [node.value]
        if isinstance(node.value, str) and re.fullmatch(r'-?[0-9]+', node.value.strip()):
            return [int(node.value)]
        return []
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return [-value for value in _numbers(node.operand)]
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == 'range' and len(node.args) >= 2):
        stops = _numbers(node.args[1])
        return _numbers(node.args[0]) + [stop - 1 for stop in stops]
    if isinstance(node, ast.Subscript):  # DOMAINS[3]: an index, not a domain
        return _numbers(node.value)
    return [value for child in ast.iter_child_nodes(node) for value in _numbers(child)]


def _column(rows, index):
    """Element ``index`` of each tuple or list literal in ``rows`` (a tuple or list literal)."""
    if not isinstance(rows, (ast.Tuple, ast.List)):
        return []
    return [row.elts[index] for row in rows.elts
            if isinstance(row, (ast.Tuple, ast.List)) and len(row.elts) > index]


def _domain_positions(target):
    """Positions of the names with ``domain`` in them in a loop target (a name or a tuple)."""
    if isinstance(target, ast.Tuple):
        return [i for i, element in enumerate(target.elts) if _is_domain_name(element)]
    return [None] if _is_domain_name(target) else []


def _loop_domains(target, iterable):
    found = []
    for position in _domain_positions(target):
        values = (iterable.elts if isinstance(iterable, (ast.Tuple, ast.List)) else []) \
            if position is None else _column(iterable, position)
        found += [value for node in values for value in _numbers(node)]
    return found


def domain_parameters(source):
    """Functions defined in ``source`` with a ``domain`` parameter: name -> its positions."""
    functions = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            positions = [i for i, arg in enumerate(node.args.posonlyargs + node.args.args)
                         if 'domain' in arg.arg.lower()]
            if positions:
                functions[node.name] = positions
    return functions


def literal_domains(source, functions=None):
    """Every ROS domain written as a number in Python ``source``: a list of (line, value).

    Args:
        source: Python source text.
        functions: Further functions with a domain parameter (:func:`domain_parameters`
            of the helpers the source imports); those defined in ``source`` are added.
    """
    functions = dict(functions or {}, **domain_parameters(source))
    found = []

    def add(node, values):
        found.extend((node.lineno, value) for value in values)

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.keyword) and node.arg is not None and (
                node.arg in _DOMAIN_KEYWORDS or 'domain' in node.arg.lower()):
            add(node.value, _numbers(node.value))
        elif isinstance(node, ast.Call) and (getattr(node.func, 'id', None) in functions
                                             or getattr(node.func, 'attr', None) in functions):
            name = getattr(node.func, 'id', None) or node.func.attr
            for position in functions[name]:
                if position < len(node.args):
                    add(node.args[position], _numbers(node.args[position]))
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                named = target.elts if isinstance(target, ast.Tuple) else [target]
                slice_ = getattr(target, 'slice', None)
                if any(_is_domain_name(t) for t in named) or (
                        isinstance(slice_, ast.Constant) and slice_.value == 'ROS_DOMAIN_ID'):
                    if node.value is not None:
                        add(node, _numbers(node.value))
        elif isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'ROS_DOMAIN_ID':
                    add(value, _numbers(value))
        elif isinstance(node, (ast.List, ast.Tuple)):
            for before, after in zip(node.elts, node.elts[1:]):
                if isinstance(before, ast.Constant) and before.value == '--domain-id':
                    add(after, _numbers(after))
        elif isinstance(node, (ast.For, ast.comprehension)):
            add(node.iter, _loop_domains(node.target, node.iter))
        elif (isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'parametrize'
              and len(node.args) >= 2 and isinstance(node.args[0], ast.Constant)):
            names = [name.strip() for name in str(node.args[0].value).split(',')]
            for position, name in enumerate(names):
                if 'domain' in name.lower():
                    rows = node.args[1]
                    values = rows.elts if len(names) == 1 and isinstance(
                        rows, (ast.Tuple, ast.List)) else _column(rows, position)
                    add(rows, [v for element in values for v in _numbers(element)])
    return found


def _helpers():
    """The domain parameters of the functions every test file may import (node_processes)."""
    with open(os.path.join(TEST_DIR, 'node_processes.py'), encoding='utf-8') as stream:
        return domain_parameters(stream.read())


def _test_sources():
    return sorted(glob.glob(os.path.join(TEST_DIR, '*.py')))


def test_the_scan_finds_domains_in_every_form_they_were_written():
    """The scan reports each way a domain is written (so a domain above 101 cannot hide)."""
    source = """
import pytest
A_DOMAIN, B_DOMAIN = 70, 71
SERVO_DOMAINS = range(21, 36)
env = dict(os.environ, ROS_DOMAIN_ID='12')
env['ROS_DOMAIN_ID'] = str(10)
other = {'ROS_DOMAIN_ID': '13'}
rclpy.init(context=context, domain_id=100)
command = ['takegaki', 'run', 'x.yaml', '--domain-id', '95']
runs = [start(d) for domain in (50, 51)]
for domain_id, policy in ((53, 'gravity'), (54, 'zero')):
    pass
@pytest.mark.parametrize('signum, domain_id', [(2, 36), (15, 37)])
def test_x(signum, domain_id):
    domain_id = 43
    node = ros_node(DOMAINS[3])
def ros_env(domain_id):
    return {}
def start_bridge(tmp_path, domain, *params):
    return ros_env(domain)
env = ros_env(11)
bridge = start_bridge(tmp_path, 52, 'period_s:=0.001')
servo = start_node('takegaki_control.ros.servo_node', tmp_path, 22)
"""
    values = sorted(value for _, value in literal_domains(source, _helpers()))
    assert values == [10, 11, 12, 13, 21, 22, 35, 36, 37, 43, 50, 51, 52, 53, 54, 70, 71, 95,
                      100]


def test_the_domain_table_is_disjoint_and_within_0_101():
    """conftest.TEST_DOMAINS: ranges within 0-101, disjoint, apart from the runner's pool."""
    owners = {}
    ranges = dict(TEST_DOMAINS, **{'takegaki run': DOMAIN_ID_POOL})
    for name, domains in ranges.items():
        assert len(domains) > 0 and domains.step == 1, name
        assert 0 <= domains.start and domains.stop - 1 <= MAX_DOMAIN_ID, name
        for domain_id in domains:
            assert domain_id not in owners, (domain_id, owners.get(domain_id), name)
            owners[domain_id] = name
    assert DOMAIN_ID_RANGE == range(0, MAX_DOMAIN_ID + 1)


def test_contributing_shows_the_domain_table():
    """CONTRIBUTING.md's table of domains is conftest.TEST_DOMAINS plus the runner's pool."""
    with open(os.path.join(ROOT, 'CONTRIBUTING.md'), encoding='utf-8') as stream:
        text = stream.read()
    table = {}
    for first, last, owner in re.findall(
            r'^\| (\d+)(?:–(\d+))? \| `([^`]+)`', text, flags=re.MULTILINE):
        table[owner] = range(int(first), int(last or first) + 1)
    assert table == dict(TEST_DOMAINS, **{'takegaki run': DOMAIN_ID_POOL})


@pytest.mark.parametrize('path', _test_sources(), ids=os.path.basename)
def test_no_test_file_uses_a_domain_above_101_or_outside_its_range(path):
    """Every domain a test file writes is in 0-101 and in the file's own range of the table."""
    name = os.path.basename(path)
    with open(path, encoding='utf-8') as stream:
        source = stream.read()
    found = literal_domains(source, _helpers())
    outside = [(line, value) for line, value in found if not 0 <= value <= MAX_DOMAIN_ID]
    assert not outside, f'{name}: domains above {MAX_DOMAIN_ID} (line, value): {outside}'
    if name in NOT_OWNING:
        return
    uses_domains = re.search(r'ROS_DOMAIN_ID|domain_id', source) is not None
    if uses_domains:
        assert name in TEST_DOMAINS, f'{name} uses ROS domains but owns no range in TEST_DOMAINS'
        assert 'domain_range(__file__)' in source, f'{name}: take domains from domain_range'
    if name in TEST_DOMAINS:
        stray = [(line, value) for line, value in found if value not in TEST_DOMAINS[name]]
        assert not stray, f'{name}: domains outside {TEST_DOMAINS[name]}: {stray}'
