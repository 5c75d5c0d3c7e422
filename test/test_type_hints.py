"""Type hints of the public core API (model, task, law, references), checked by mypy.

Two checks: every public function and method of the core packages is
annotated (each parameter but ``self``/``cls``, and the return), and mypy
(pinned in requirements-test.txt, configured by ``mypy.ini``) finds no error
in them.
"""

import ast
import glob
import os

from conftest import ROOT
import pytest

CORE_PACKAGES = ('model', 'task', 'law', 'references')


def _public_functions(path):
    """(name, node) of the public functions and methods of a module (nested ones left out)."""
    with open(path, encoding='utf-8') as stream:
        tree = ast.parse(stream.read(), filename=path)
    scopes = [(tree, '')]
    while scopes:
        scope, prefix = scopes.pop()
        for node in scope.body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
                scopes.append((node, f'{prefix}{node.name}.'))
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                public = not node.name.startswith('_') or (
                    node.name.startswith('__') and node.name.endswith('__'))
                if public:
                    yield f'{prefix}{node.name}', node


def unannotated(root):
    """``path:line name`` of each public function missing a parameter or return annotation."""
    missing = []
    for package in CORE_PACKAGES:
        for path in sorted(glob.glob(os.path.join(root, 'takegaki_control', package, '*.py'))):
            for name, node in _public_functions(path):
                arguments = node.args
                parameters = arguments.posonlyargs + arguments.args + arguments.kwonlyargs
                parameters += [a for a in (arguments.vararg, arguments.kwarg) if a is not None]
                bare = [a.arg for a in parameters
                        if a.annotation is None and a.arg not in ('self', 'cls')]
                if bare or node.returns is None:
                    where = os.path.relpath(path, root)
                    what = f' parameters {bare}' if bare else ''
                    what += ' return' if node.returns is None else ''
                    missing.append(f'{where}:{node.lineno} {name}:{what}')
    return missing


def test_the_public_core_api_is_annotated():
    """Every public function/method of model, task, law and references has full annotations."""
    missing = unannotated(ROOT)
    assert not missing, 'not annotated:\n' + '\n'.join(missing)


def test_the_annotation_check_finds_a_bare_function(tmp_path):
    """The check flags a public function without annotations and passes an annotated one."""
    law = tmp_path / 'takegaki_control' / 'law'
    law.mkdir(parents=True)
    (law / 'planted.py').write_text('def bare(x, y: int):\n    return x\n\n\n'
                                    'def typed(x: int) -> int:\n    return x\n\n\n'
                                    'class A:\n    def method(self, q) -> None:\n        pass\n\n'
                                    '    def _private(self, q):\n        pass\n')
    assert unannotated(str(tmp_path)) == [
        "takegaki_control/law/planted.py:1 bare: parameters ['x'] return",
        "takegaki_control/law/planted.py:10 A.method: parameters ['q']"]


def test_mypy_finds_no_error_in_the_core():
    """Mypy (mypy.ini: the four core packages) reports no error."""
    api = pytest.importorskip('mypy.api', reason='mypy is not installed (requirements-test.txt)')
    paths = [os.path.join(ROOT, 'takegaki_control', package) for package in CORE_PACKAGES]
    stdout, stderr, status = api.run(['--config-file', os.path.join(ROOT, 'mypy.ini'),
                                      '--no-incremental', '--cache-dir', os.devnull] + paths)
    assert status == 0, stdout + stderr
