"""Resuming a sweep: which points an output directory already holds, and whether it may.

A sweep writes ``OUT/sweep.json`` (its name, point count, columns and a
fingerprint: the SHA-256 of the columns and of every point's scenario) before
its first run. Run again with the same ``--out``, it runs only the points
without a row in ``OUT/results.csv``; a directory holding another sweep
(another fingerprint) is refused, naming ``--out``, instead of mixing rows.
"""

import hashlib
import json
import os

from takegaki_control.errors import ConfigError

MANIFEST_FILE = 'sweep.json'


def fingerprint(columns, tasks):
    """SHA-256 (hex) of the columns and of each point's number and scenario."""
    digest = hashlib.sha256()
    digest.update(json.dumps(list(columns)).encode())
    for task in tasks:
        digest.update(json.dumps([task['point'], task['scenario']], sort_keys=True).encode())
    return digest.hexdigest()


def claim(out_dir, name, columns, tasks, table):
    """Check (or write) the manifest and return the points already finished.

    Args:
        out_dir: The sweep's output directory.
        name: The sweep's name.
        columns: The table's columns.
        tasks: Every point's task (``point_scenarios``).
        table: The ``ResultsTable``.

    Returns:
        set: ``point`` numbers with a row in the table.

    Raises:
        ConfigError: ``--out`` holds another sweep's rows or manifest.
    """
    path = os.path.join(out_dir, MANIFEST_FILE)
    manifest = {'name': name, 'points': len(tasks), 'columns': list(columns),
                'fingerprint': fingerprint(columns, tasks)}
    if os.path.isfile(path):
        with open(path, encoding='utf-8') as stream:
            held = json.load(stream)
        if held.get('fingerprint') != manifest['fingerprint']:
            raise ConfigError('--out', out_dir,
                              f"holds sweep {held.get('name')!r} with other points or columns "
                              '(its sweep.json); give another --out or remove it')
    elif table.header() is not None:
        raise ConfigError('--out', out_dir, 'holds a results.csv without sweep.json; give '
                          'another --out or remove it')
    header = table.header()
    if header is not None and header != tuple(columns):
        raise ConfigError('--out', out_dir, 'its results.csv has other columns than this '
                          'sweep; give another --out or remove it')
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(manifest, stream, indent=2)
        stream.write('\n')
    finished = table.finished_points()
    known = {task['point'] for task in tasks}
    return finished & known
