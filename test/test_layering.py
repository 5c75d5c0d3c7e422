"""Layering: ROS imports stay in the ROS adapters; the core never imports the outer layers.

Every module of ``takegaki_control`` and ``sim_bridge`` (and ``setup.py``) is
parsed with ``ast`` (imports inside functions count too). Two rules:

- rclpy and the ROS message packages are imported only in
  ``takegaki_control/ros/`` and ``sim_bridge/bridge_node.py`` (the test, bench
  and launch trees are not scanned: they are allowed to);
- the core (``model/``, ``task/``, ``law/``, ``references/``) imports none of
  ``takegaki_control``'s ROS, runner, certificate, bag or cli modules;
- ``sweeps/`` runs in process only: it imports none of the ROS layer, the ROS
  runner and its processes and domains, or the bag.
"""

import ast
import os

from conftest import ROOT

#: rclpy and the ROS message/interface packages.
ROS_PACKAGES = ('rclpy', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs', 'diagnostic_msgs',
                'rcl_interfaces', 'builtin_interfaces')
#: Scanned trees (relative to the package root).
SCANNED = ('takegaki_control', 'sim_bridge', 'setup.py')
#: Where ROS imports belong: a directory (ending in /) or a file.
ROS_ALLOWED = ('takegaki_control/ros/', 'sim_bridge/bridge_node.py')
#: The core layers and what they must not import.
CORE = ('takegaki_control/model/', 'takegaki_control/task/', 'takegaki_control/law/',
        'takegaki_control/references/')
OUTER = ('takegaki_control.ros', 'takegaki_control.runners', 'takegaki_control.certificates',
         'takegaki_control.bag', 'takegaki_control.cli')
#: The sweeps (in-process runs only) and what they must not import.
SWEEPS = 'takegaki_control/sweeps/'
NOT_IN_SWEEPS = ('takegaki_control.ros', 'takegaki_control.runners.ros_runner',
                 'takegaki_control.runners.processes', 'takegaki_control.runners.domains',
                 'takegaki_control.bag')


def _modules(root):
    """Relative paths (with /) of the .py files of the scanned trees under ``root``."""
    for entry in SCANNED:
        path = os.path.join(root, entry)
        if os.path.isfile(path):
            yield entry
            continue
        for directory, subdirectories, files in os.walk(path):
            subdirectories[:] = sorted(d for d in subdirectories if d != '__pycache__')
            for name in sorted(files):
                if name.endswith('.py'):
                    yield os.path.relpath(os.path.join(directory, name), root).replace(
                        os.sep, '/')


def _package_of(relative):
    """Dotted package of a module path (``takegaki_control/law/servo.py`` -> ...law)."""
    parts = relative[:-len('.py')].split('/')
    return '.'.join(parts[:-1]) if parts[-1] != '__init__' else '.'.join(parts[:-1])


def imports(relative, source):
    """(line, absolute dotted name) of every import in a module, relative ones resolved."""
    found = []
    for node in ast.walk(ast.parse(source, filename=relative)):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                package = _package_of(relative).split('.')
                package = package[:len(package) - (node.level - 1)]
                base = '.'.join(package + ([base] if base else []))
            found.append((node.lineno, base))
            # ``from takegaki_control import ros`` imports the subpackage itself.
            found.extend((node.lineno, f'{base}.{alias.name}') for alias in node.names
                         if alias.name != '*')
    return found


def _within(name, packages):
    return any(name == package or name.startswith(package + '.') for package in packages)


def layering_violations(root):
    """Every import that breaks a layering rule, as ``path:line: reason`` strings.

    One entry per line and rule (``from a.b import c`` names ``a.b``, or
    ``a.b.c`` when only the imported submodule breaks the rule).
    """
    violations = {}
    for relative in _modules(root):
        with open(os.path.join(root, relative), encoding='utf-8') as stream:
            source = stream.read()
        ros_allowed = any(relative == allowed or (allowed.endswith('/')
                                                  and relative.startswith(allowed))
                          for allowed in ROS_ALLOWED)
        core = relative.startswith(CORE)
        for line, name in imports(relative, source):
            if not ros_allowed and _within(name, ROS_PACKAGES):
                violations.setdefault((relative, line, 'ros'), (
                    f'{relative}:{line}: imports {name} (ROS) outside the ROS adapters '
                    f'({", ".join(ROS_ALLOWED)})'))
            if core and _within(name, OUTER):
                violations.setdefault((relative, line, 'core'), (
                    f'{relative}:{line}: core module imports {name} (an outer layer)'))
            if relative.startswith(SWEEPS) and _within(name, NOT_IN_SWEEPS):
                violations.setdefault((relative, line, 'sweeps'), (
                    f'{relative}:{line}: sweeps module imports {name} (sweeps run in '
                    'process, without ROS)'))
    return [violations[key] for key in sorted(violations)]


def test_the_tree_keeps_its_layers():
    """No ROS import outside the ROS adapters; model/task/law/references import no outer layer."""
    assert len(list(_modules(ROOT))) > 50       # the scan sees the package
    violations = layering_violations(ROOT)
    assert not violations, 'layering violations:\n' + '\n'.join(violations)


PLANTED = {
    # A ROS import in the law layer, inside a function, and an import of the runners.
    'takegaki_control/law/planted.py': ('"""Planted."""\n\nimport numpy as np\n\n\n'
                                        'def spin():\n    """Spin."""\n    import rclpy\n'
                                        '    from takegaki_control.runners.scenario import '
                                        'Scenario\n    return rclpy, Scenario, np\n'),
    # Relative imports of the ROS layer and of a message package from the model.
    'takegaki_control/model/planted.py': ('"""Planted."""\n\nfrom ..ros import servo_node\n'
                                          'from std_msgs.msg import Header\n'),
    # ``from takegaki_control import cli`` in references/.
    'takegaki_control/references/planted.py': ('"""Planted."""\n\n'
                                               'from takegaki_control import cli\n'),
    # A ROS import in the ROS layer and in the bridge node: allowed.
    'takegaki_control/ros/planted.py': '"""Planted."""\n\nimport rclpy.node\n',
    'sim_bridge/bridge_node.py': '"""Planted."""\n\nfrom sensor_msgs.msg import JointState\n',
    # The sweeps may not start ROS runs.
    'takegaki_control/sweeps/planted.py': ('"""Planted."""\n\n'
                                           'from takegaki_control.runners import ros_runner\n'),
    # A runner may import the core.
    'takegaki_control/runners/planted.py': '"""Planted."""\n\nfrom takegaki_control import law\n',
}


def test_the_checker_flags_planted_violations(tmp_path, capsys):
    """Bad imports planted in a copy of the layout are each flagged with file and line."""
    for relative, text in PLANTED.items():
        path = tmp_path / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding='utf-8')
    violations = layering_violations(str(tmp_path))
    with capsys.disabled():
        print('\nplanted violations found:\n  ' + '\n  '.join(violations))
    flagged = {violation.split(': ', 1)[0] for violation in violations}
    assert flagged == {'takegaki_control/law/planted.py:8', 'takegaki_control/law/planted.py:9',
                       'takegaki_control/model/planted.py:3',
                       'takegaki_control/model/planted.py:4',
                       'takegaki_control/references/planted.py:3',
                       'takegaki_control/sweeps/planted.py:3'}
    assert any('imports rclpy (ROS)' in v for v in violations)
    assert any('imports takegaki_control.runners.scenario' in v for v in violations)
    assert any('imports takegaki_control.ros' in v and 'model' in v for v in violations)
    assert any('imports takegaki_control.cli' in v for v in violations)
    assert any('sweeps module imports takegaki_control.runners.ros_runner' in v
               for v in violations)
