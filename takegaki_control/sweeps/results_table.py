"""The results table of a sweep: one CSV row per run, appended as each run finishes.

CSV, not Parquet: a row is appended and flushed the moment its run ends, so
a sweep stopped by Ctrl-C (or killed) keeps every finished row in a file that
is whole up to its last newline, with no footer to write and no new
dependency; it opens in a spreadsheet, pandas, polars or ``csv`` as it is.
A sweep's rows number hundreds to thousands, far below where a columnar
format would pay off. When the sweep is complete the rows are rewritten in
point order (atomically), so two executors give the same file byte for byte.

Cells: numbers as Python writes them (floats with ``repr``: read back
exactly), ``true``/``false``, an empty cell for a missing value (a metric the
run has not, or JSON ``null``), lists as JSON, strings as they are.
"""

import csv
import io
import json
import math
import os

RESULTS_FILE = 'results.csv'


def encode(value):
    """A cell's text for ``value``."""
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def decode(text):
    """The value of a cell (see the module docstring)."""
    if text == '':
        return None
    if text in ('true', 'false'):
        return text == 'true'
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    if text[:1] in '[{':
        try:
            return json.loads(text)
        except ValueError:
            pass
    return text


def read_rows(path):
    """The rows of a results table as mappings column -> value (decoded)."""
    with open(path, newline='', encoding='utf-8') as stream:
        return [{key: decode(value) for key, value in row.items()}
                for row in csv.DictReader(stream)]


class ResultsTable:
    """An append-only CSV table with fixed columns.

    Args:
        path: The CSV file.
        columns: Column names, in order.
    """

    def __init__(self, path, columns):
        self.path = path
        self.columns = tuple(columns)
        self._stream = None

    def header(self):
        """The columns of the file on disk, or None if it does not exist or is empty."""
        if not os.path.isfile(self.path):
            return None
        with open(self.path, newline='', encoding='utf-8') as stream:
            first = stream.readline()
        if not first.endswith('\n'):
            return None
        return tuple(next(csv.reader([first])))

    def finished_points(self):
        """The ``point`` numbers of the rows on disk (a torn last line is cut off first)."""
        if self.header() is None:
            return set()
        self.cut_torn_line()
        return {row['point'] for row in read_rows(self.path)}

    def cut_torn_line(self):
        """Cut a last line without its newline (a row whose write was interrupted)."""
        if not os.path.isfile(self.path):
            return
        with open(self.path, 'rb+') as stream:
            data = stream.read()
            end = data.rfind(b'\n') + 1
            if end < len(data):
                stream.truncate(end)

    def open_for_append(self):
        """Open for appending (writing the header to a new or empty file)."""
        new = self.header() is None
        self._stream = open(self.path, 'w' if new else 'a', newline='', encoding='utf-8')
        if new:
            self._write(self.columns)

    def _write(self, cells):
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator='\n').writerow(cells)
        self._stream.write(buffer.getvalue())     # one write per row
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def append(self, row):
        """Append one row (a mapping column -> value; missing columns are empty)."""
        self._write([encode(row.get(column)) for column in self.columns])

    def close(self):
        """Close the file (rows already appended are on disk)."""
        if self._stream is not None:
            self._stream.close()
            self._stream = None

    def sort(self):
        """Rewrite the rows in point order, atomically (rename over the old file)."""
        with open(self.path, newline='', encoding='utf-8') as stream:
            reader = csv.reader(stream)
            header = next(reader)
            rows = list(reader)
        index = header.index('point')
        rows.sort(key=lambda cells: int(cells[index]))
        temporary = f'{self.path}.tmp'
        with open(temporary, 'w', newline='', encoding='utf-8') as stream:
            writer = csv.writer(stream, lineterminator='\n')
            writer.writerow(header)
            writer.writerows(rows)
        os.replace(temporary, self.path)
