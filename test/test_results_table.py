"""Tests of takegaki_control.sweeps.results_table: exact cells, torn lines, point order."""

from takegaki_control.sweeps.results_table import decode, encode, read_rows, ResultsTable


def test_cells_read_back_exactly():
    """Floats (repr), integers, booleans, missing values, lists and text survive the CSV."""
    values = [0.1 + 0.2, 1e-300, -3, True, False, None, [1.5, 2], 'fixed', 'a, "b"']
    assert [decode(encode(v)) for v in values] == values
    assert encode(float('nan')) == ''                   # a non-finite metric is missing


def test_a_torn_last_line_is_cut_off_so_its_point_runs_again(tmp_path):
    """A row cut mid-line (a killed writer) is dropped; whole rows are kept."""
    table = ResultsTable(str(tmp_path / 'results.csv'), ('point', 'value'))
    table.open_for_append()
    table.append({'point': 0, 'value': 1.0})
    table.append({'point': 1, 'value': 2.0})
    table.close()
    with open(table.path, 'a', encoding='utf-8') as stream:
        stream.write('2,3.0')                           # no newline: torn
    assert table.finished_points() == {0, 1}
    assert [row['point'] for row in read_rows(table.path)] == [0, 1]


def test_sort_rewrites_the_rows_in_point_order(tmp_path):
    """Rows appended as runs finish (any order) end sorted by point, nothing lost."""
    table = ResultsTable(str(tmp_path / 'results.csv'), ('point', 'value'))
    table.open_for_append()
    for point in (3, 0, 2, 1):
        table.append({'point': point, 'value': point * 0.5})
    table.close()
    table.sort()
    assert read_rows(table.path) == [{'point': p, 'value': p * 0.5} for p in range(4)]
