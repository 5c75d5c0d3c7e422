"""The import graph of ``sim_bridge.devices`` is a tree: no module imports back up its chain.

Every ``import`` statement counts, also one inside a function (a lazy import
hides a cycle from the interpreter but not from this graph).
"""

import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEVICES = os.path.join(ROOT, 'sim_bridge', 'devices')
PACKAGE = 'sim_bridge.devices'
MODULES = sorted(name[:-3] for name in os.listdir(DEVICES)
                 if name.endswith('.py') and name != '__init__.py')


def imported_devices(module):
    """The ``sim_bridge.devices`` modules that ``module``'s source imports anywhere."""
    with open(os.path.join(DEVICES, f'{module}.py'), encoding='utf-8') as stream:
        tree = ast.parse(stream.read())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f'{node.module}.{alias.name}' for alias in node.names]
        elif isinstance(node, ast.ImportFrom):  # relative: from . import x / from .x import y
            base = PACKAGE if node.level == 1 else None
            names = [] if base is None else [
                f'{base}.{node.module}' if node.module else f'{base}.{alias.name}'
                for alias in node.names]
        else:
            continue
        for name in names:
            if name.startswith(PACKAGE + '.') and name[len(PACKAGE) + 1:] in MODULES:
                found.add(name[len(PACKAGE) + 1:])
    return found


def find_cycle(graph):
    """A list of modules forming an import cycle of ``graph``, or None."""
    state = {}
    path = []

    def visit(node):
        state[node] = 'open'
        path.append(node)
        for successor in sorted(graph[node]):
            if state.get(successor) == 'open':
                return path[path.index(successor):] + [successor]
            if successor not in state:
                cycle = visit(successor)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 'done'
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_cycle_finder_finds_a_cycle():
    """The checker itself: a two-module circle is reported, a chain is not."""
    assert find_cycle({'a': {'b'}, 'b': {'a'}}) == ['a', 'b', 'a']
    assert find_cycle({'a': {'b'}, 'b': set()}) is None


def test_device_imports_have_no_cycle():
    """No chain of imports (lazy ones too) among the devices modules leads back to its start."""
    graph = {module: imported_devices(module) for module in MODULES}
    assert set(MODULES) >= {'channel_device', 'device_config', 'backlash'}
    assert find_cycle(graph) is None, f'import cycle: {find_cycle(graph)}'


@pytest.mark.parametrize('module', MODULES)
def test_each_devices_module_imports_alone(module):
    """Each devices module imports first thing in a fresh interpreter, without the package.

    ``sim_bridge/__init__`` is bypassed (an empty package stands in), so the
    module and what it imports are the only code run: the import order of the
    package cannot hide a circle.
    """
    code = ('import sys, types\n'
            "package = types.ModuleType('sim_bridge')\n"
            f"package.__path__ = [{os.path.join(ROOT, 'sim_bridge')!r}]\n"
            "sys.modules['sim_bridge'] = package\n"
            f'import {PACKAGE}.{module}\n')
    result = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
