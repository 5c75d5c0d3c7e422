"""CPU time and process look-up from Linux ``/proc``, shared by the benches."""

import math
import os


def process_cpu_s(pid):
    """User + system CPU time (s) of process ``pid`` so far, NaN if it is gone."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            fields = stat.read().rsplit(')', 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def node_processes(marker, roles):
    """Map role -> pid of the running processes whose command line contains ``marker``.

    Args:
        marker: Text every wanted command line contains (e.g. the run's directory).
        roles: Mapping role -> text that names the role's program in a command line.
    """
    found = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as stream:
                command = stream.read().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if marker not in command:
            continue
        for role, program in roles.items():
            if program in command:
                found[role] = int(entry)
    return found
