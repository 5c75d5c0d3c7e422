"""Fig. 7-3's final hand error with each emulated device alone (issue 10), in-process.

Each variant is the ideal compare run of ``fig7_3.yaml`` (true velocity, no
delay, rotor inertia and cup kept) with one device (or the delay, or the
differenced velocity) put back; ``all`` is the scenario as shipped and
``all_but_friction`` it without friction. Prints one JSON line per variant:
the final true hand-position error (mm, ``hand_final_error_mm``) and its
median and maximum over the last 10 s. The table is in fig7_3.yaml.

Run: ``.venv/bin/python bench/bench_cup_error_by_device.py [--duration-s 30] [variant ...]``
(about 30-60 s of wall time per variant on one core).
"""

import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from takegaki_control.analysis.metrics import compute_metrics  # noqa: E402
from takegaki_control.runners.inprocess_runner import run_inprocess  # noqa: E402
from takegaki_control.runners.scenario import Scenario  # noqa: E402

NO_DEVICES = {'amplifier': None, 'friction': None, 'backlash': None, 'potentiometer': None}


def variants(devices):
    """Overrides of each variant, by name, given the scenario's ``devices`` section."""
    def alone(section=None, values=None, delay_cycles=0, velocity='measured'):
        chosen = dict(NO_DEVICES)
        if section is not None:
            chosen[section] = values
        return {'devices': chosen, 'computation_delay_cycles': delay_cycles,
                'servo': {'velocity': {'source': velocity}}}

    sensor = devices['potentiometer']
    return {
        'ideal': alone(),
        'friction': alone('friction', devices['friction']),
        'backlash': alone('backlash', devices['backlash']),
        'amplifier': alone('amplifier', devices['amplifier']),
        'quantisation': alone('potentiometer', {'resolution_rad': sensor['resolution_rad'],
                                                'noise_std_rad': 0.0}),
        'noise': alone('potentiometer', {'resolution_rad': 0.0,
                                         'noise_std_rad': sensor['noise_std_rad']}),
        'delay': alone(delay_cycles=1),
        'differenced_velocity': alone(velocity='difference'),
        'delay_and_differenced': alone(delay_cycles=1, velocity='difference'),
        'all': {},
        'all_but_friction': {'devices': {'friction': None}},
    }


def hand_errors(scenario):
    """(final error, median and max of the last 10 s) of the true hand position, mm."""
    series = run_inprocess(scenario).series
    metrics = compute_metrics(series, scenario.analysis['tolerance'])
    hand = [series.component_index(name) for name in ('x', 'y', 'z')]
    error_mm = 1e3 * np.linalg.norm(series['hand_position'] - series['y_ref'][-1, hand], axis=1)
    last = series.t_s >= series.t_s[-1] - 10.0
    return (metrics['run']['experiment']['hand_final_error_mm'],
            float(np.median(error_mm[last])), float(np.max(error_mm[last])))


def main():
    """Run the chosen variants and print their hand errors."""
    base = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', 'fig7_3.yaml'))
    table = variants(base.raw['devices'])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration-s', type=float, default=30.0)
    parser.add_argument('variant', nargs='*', help=f'any of {", ".join(table)} (default all)')
    arguments = parser.parse_args()
    unknown = sorted(set(arguments.variant) - set(table))
    if unknown:
        parser.error(f'unknown variant(s) {unknown}')
    for name in arguments.variant or list(table):
        overrides = dict(table[name], duration_s=arguments.duration_s)
        final_mm, median_mm, max_mm = hand_errors(base.variant(overrides))
        print(json.dumps({'variant': name, 'final_mm': round(final_mm, 3),
                          'median_last_10_s_mm': round(median_mm, 3),
                          'max_last_10_s_mm': round(max_mm, 3)}), flush=True)


if __name__ == '__main__':
    main()
