"""The analysis of a finished sweep, by the spec's ``analysis.kind``, written beside the table.

``region_of_attraction`` (``roa_analysis``), ``gain_map`` (``gain_map_analysis``)
and ``robustness`` (``robustness_analysis``) each read ``results.csv`` and
write ``analysis.json`` and their figure into the sweep's directory.
"""

import json
import os

from takegaki_control.sweeps.results_table import read_rows, RESULTS_FILE

ANALYSIS_FILE = 'analysis.json'


def analyse_sweep(spec, out_dir):
    """Run the spec's analysis on ``out_dir/results.csv``; return what ``analysis.json`` holds."""
    from takegaki_control.sweeps.gain_map_analysis import analyse_gain_map
    from takegaki_control.sweeps.roa_analysis import analyse_region
    from takegaki_control.sweeps.robustness_analysis import analyse_robustness

    kinds = {'region_of_attraction': analyse_region, 'gain_map': analyse_gain_map,
             'robustness': analyse_robustness}
    rows = read_rows(os.path.join(out_dir, RESULTS_FILE))
    result = kinds[spec.analysis['kind']](spec, out_dir, rows)
    with open(os.path.join(out_dir, ANALYSIS_FILE), 'w', encoding='utf-8') as stream:
        json.dump(result, stream, indent=2, allow_nan=False)
        stream.write('\n')
    return result
