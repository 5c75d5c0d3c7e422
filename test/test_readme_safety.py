"""The README's Safety table: every row names tests that exist and check what the row claims.

The table lists each bad input and fault class the nodes and tools were tried
with, what each gets, and the tests that keep it true. A row whose test is
renamed or deleted would silently stop being checked; this file fails then.
"""

import ast
import os
import re

from conftest import ROOT

README = os.path.join(ROOT, 'README.md')
TEST_REFERENCE = re.compile(r'`(test_[A-Za-z0-9_]+\.py)::(test_[A-Za-z0-9_]+)`')


def _safety_rows():
    """The table rows of the README's '## Safety' section, as lists of cells."""
    with open(README, encoding='utf-8') as stream:
        text = stream.read()
    match = re.search(r'^## Safety\n(.*?)(?=^## )', text, flags=re.MULTILINE | re.DOTALL)
    assert match, 'README.md has no "## Safety" section'
    rows = []
    for line in match.group(1).splitlines():
        cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
        if line.startswith('|') and not set(''.join(cells)) <= set('-: '):
            rows.append(cells)
    return rows[1:]


def _test_names(file_name):
    """The names of the test functions defined in ``test/<file_name>``."""
    path = os.path.join(ROOT, 'test', file_name)
    if not os.path.isfile(path):
        return set()
    with open(path, encoding='utf-8') as stream:
        tree = ast.parse(stream.read(), filename=path)
    return {node.name for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.name.startswith('test_')}


def test_safety_table_is_not_empty_and_every_row_names_a_test():
    """The Safety section has a table of many classes, and each row names at least one test."""
    rows = _safety_rows()
    assert len(rows) >= 30
    unnamed = [row[0] for row in rows if not TEST_REFERENCE.search(row[-1])]
    assert not unnamed, f'rows without a test: {unnamed}'


def test_every_test_the_safety_table_names_exists():
    """Each `test_file.py::test_name` in the Safety table is a test function of that file."""
    missing = []
    for row in _safety_rows():
        for file_name, test_name in TEST_REFERENCE.findall(row[-1]):
            if test_name not in _test_names(file_name):
                missing.append(f'{file_name}::{test_name}')
    assert not missing, f'the Safety table names tests that do not exist: {missing}'
