"""The README's gallery: each thesis figure reproduced, our figure, its claim, our numbers.

``scripts/gallery.sh`` (``python -m takegaki_control.runners.gallery``) runs
every shipped ``config/scenarios/fig*.yaml`` in process (or reuses a run
directory holding its ``series.npz``), redraws the run's figures, writes the
ones the gallery shows small (dpi 80, 256 colours: Pillow, matplotlib's own
dependency, pinned in ``requirements-test.txt``) into ``docs/gallery/``, the metrics it
quotes into ``docs/gallery/metrics.json`` and the README section between
:data:`BEGIN` and :data:`END` from those metrics. Every number the README
quotes is formatted from ``metrics.json`` of a run, never typed in.

What each figure reported is in :data:`THESIS` (thesis §6.2, §7.4); what we
measured is formatted by :data:`MEASURED`. A scenario without an entry there
(a new ``fig*`` scenario) gets its description and a generic sentence.
"""

import argparse
import glob
import io
import json
import os
import re
import sys

from takegaki_control.analysis.figures import thesis_figure

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENARIO_DIR = os.path.join(ROOT, 'config', 'scenarios')
GALLERY_DIR = os.path.join(ROOT, 'docs', 'gallery')
README = os.path.join(ROOT, 'README.md')
METRICS_FILE = 'metrics.json'
DPI = 80
COLOURS = 256
BEGIN = ('<!-- gallery: written by scripts/gallery.sh from docs/gallery/metrics.json; '
         'do not edit by hand -->')
END = '<!-- gallery end -->'
_NAME = re.compile(r'^fig(\d+)_(\d+)(.*)$')

#: Figures each scenario shows (default: response.png, plus crank.png or cup_tilt.png).
FIGURES = {
    'fig6_7': ('xy_trace.png', 'response.png'),
    'fig6_7_r015': ('xy_trace.png',),
    'fig6_7_r035': ('xy_trace.png',),
    'fig7_6': ('crank.png', 'xy_trace.png'),
    'fig7_7': ('response.png', 'gains.png'),
    'fig7_8': ('response.png', 'gains.png'),
    'fig7_8_computed_torque': ('response.png',),
}

#: What the thesis reported for each figure (§6.2, §7.4).
THESIS = {
    'fig6_2': 'joint PD (3-36) with the gravity bias g(x̄), W (G.1), Q (G.2): θ2 and θ3 '
              'overshoot badly, θ4 is overdamped, settling in about 6 s',
    'fig6_3': 'the same with Q (G.3): a better response than Fig. 6-2',
    'fig6_4': 'W (G.4), Q (G.5): a good response; compensating g(x) continuously instead '
              'is sluggish',
    'fig6_5': '(3-19) in Cartesian coordinates (x, y, z, θ4), Q1 = 0: a smooth arrival '
              'in about 2 s',
    'fig6_6': '(4-3) tracking a straight line that reaches the Fig. 6-5 target at 1.75 s: '
              'it tracks well and overshoots after 1.75 s',
    'fig6_7': '(4-3) in cylindrical coordinates, one turn of a 0.20 m circle in 10 s: '
              'r is held exactly, z varies by 2 mm at most (Fig. 6-8)',
    'fig6_7_r015': 'the circle of Fig. 6-7 with r = 0.15 m: much the same result',
    'fig6_7_r035': 'the circle of Fig. 6-7 with r = 0.35 m: much the same result',
    'fig6_10': 'adaptive (5-4)/(5-11) tracks the cubic reference (T = 2 s) almost exactly; '
               'fixed gains overshoot after T and take long to recover',
    'fig6_11': 'adapting K3 alone clearly improves the tracking over adapting nothing',
    'fig6_12': 'T = 1 s: a small overshoot without adaptation, almost exact tracking with it',
    'fig6_13': 'a 2 kg load on link 4, not in g(x): fixed gains keep oscillating and never '
               'reach the target, adaptive ones track almost exactly (k at work)',
    'fig7_2': 'J.C.S. on the 6-DOF arm: the joints lag the cubic reference (T = 1.6 s), '
              'then the integral action after T removes the steady error gradually',
    'fig7_3': 'Ca.C.S. carrying a cup, its orientation held: the integral term brings the '
              'position within 2-5 mm, sometimes after more than 10 s; a beaker of ice was '
              'carried without spilling',
    'fig7_4': 'the Y axis under Ca.C.S. with a ramp reference: it always lags and '
              'approaches the target gently',
    'fig7_5': 'the Y axis with the cubic reference (T = 2.8 s): faster, it passes the '
              'trajectory transiently and converges quickly after T',
    'fig7_6': 'Cy.C.S. turns the 0.175 m crank using r = 1 m in (B-7): one turn in about '
              "26 s, slowly where the arm turns it poorly; the hand's trace is no true circle",
    'fig7_7': 'adapting K3 only: faster, on the reference until 0.5 s, then lagging and '
              'overshooting a little at the end',
    'fig7_8': 'K3 and k adapted, K3 cut off after T/2: on the reference through the whole '
              'move, almost no steady error at T = 1.6 s',
    'fig7_8_computed_torque': 'no figure of its own: Chapter 1 sets the laws against the '
                              'inverse-problem method (computed torque), which needs the exact '
                              'model; here Fig. 7-8 faces it with a 2 kg payload unknown to both',
}


# --- formatting the numbers ------------------------------------------------------------

def _g(value, digits=3):
    return 'n/a' if value is None else f'{value:.{digits}g}'


def _mm(value):
    return 'n/a' if value is None else f'{value * 1e3:.2g} mm'


def _s(value):
    return 'never' if value is None else f'{value:.2f} s'


def _from(value):
    return 'not by the end' if value is None else f'from {value:.2f} s'


def _unit(component):
    """Unit of a task component of the shipped scenarios (positions m, angles rad)."""
    return 'm' if component in ('x', 'y', 'z', 'r') else 'rad'


def _percent(value):
    return 'none' if value is None else f'{value * 100:.2g} %'


def _component(metrics, name, key):
    return metrics['components'][name][key]


def _slowest(section):
    """(component, settling time) of the last component to settle; time None if one never does.

    Components are taken by name, so a run's metrics and their copy in
    ``docs/gallery/metrics.json`` (written with sorted keys) give the same sentence.
    """
    times = {name: values['settling_time_s']
             for name, values in sorted(section['components'].items())}
    unsettled = [name for name, value in times.items() if value is None]
    if unsettled:
        return unsettled[0], None
    name = max(times, key=times.get)
    return name, times[name]


def _settles(section):
    name, time_s = _slowest(section)
    if time_s is None:
        return f'{name} never settles'
    return f'all within their band by {time_s:.2f} s'


def _experiment(section, key):
    return section['run']['experiment'][key]


def _joint_pd(metrics):
    overshoot = ', '.join(f'{name} {_percent(_component(metrics, name, "overshoot"))}'
                          for name in ('theta2', 'theta3', 'theta4'))
    text = f'overshoot {overshoot}; {_settles(metrics)}'
    compare = metrics.get('compare')
    if compare:
        text += f' ({compare["label"]}: {_settles(compare)})'
    return text


def _cartesian(metrics):
    return (f'overshoot x {_percent(_component(metrics, "x", "overshoot"))}; '
            f'{_settles(metrics)}; hand within 2 mm from '
            f'{_s(_experiment(metrics, "hand_time_within_2mm_s"))}')


def _line(metrics):
    return (f'at the end of the line (1.75 s) |e| '
            f'{_mm(_experiment(metrics, "error_at_reference_end"))}, max |e_x| '
            f'{_mm(_component(metrics, "x", "max_error"))}, overshoot x '
            f'{_percent(_component(metrics, "x", "overshoot"))}')


def _circle(metrics):
    text = (f'max |e_r| {_mm(_component(metrics, "r", "max_error"))}, max |e_z| '
            f'{_mm(_component(metrics, "z", "max_error"))}')
    compare = metrics.get('compare')
    if compare:
        text += (f' ({compare["label"]}: |e_r| {_mm(compare["components"]["r"]["max_error"])}, '
                 f'|e_z| {_mm(compare["components"]["z"]["max_error"])})')
    return text


def _rms(section):
    """RMS over the run of the error, the largest over components (task units)."""
    name = max(section['components'], key=lambda n: section['components'][n]['rms_error'])
    return name, section['components'][name]['rms_error']


def _adaptive(metrics):
    compare = metrics['compare']
    name, ours = _rms(metrics)
    other = compare['components'][name]['rms_error']
    return (f'largest RMS error ({name}) {_g(ours)} {_unit(name)} adaptive vs {_g(other)} '
            f'{_unit(name)} {compare["label"]}; {_settles(metrics)} ({compare["label"]}: '
            f'{_settles(compare)})')


def _joint_experiment(metrics):
    compare = metrics['compare']
    return (f'RMS error {_g(_experiment(metrics, "rms_error_norm"))} rad emulated / '
            f'{_g(_experiment(compare, "rms_error_norm"))} rad ideal hardware, '
            f'|e(T)| {_g(_experiment(metrics, "error_at_reference_end"))} / '
            f'{_g(_experiment(compare, "error_at_reference_end"))} rad, every joint within 2 '
            f'potentiometer steps {_from(_experiment(metrics, "joint_time_within_2_steps_s"))}'
            f' / {_from(_experiment(compare, "joint_time_within_2_steps_s"))}')


def _versus(metrics):
    compare = metrics['compare']
    label = compare['label'].replace('_', ' ')
    return (f'RMS error {_g(_experiment(metrics, "rms_error_norm"))} rad against '
            f'{_g(_experiment(compare, "rms_error_norm"))} rad with {label}, |e(T)| '
            f'{_g(_experiment(metrics, "error_at_reference_end"))} / '
            f'{_g(_experiment(compare, "error_at_reference_end"))} rad')


def _crank(metrics):
    compare = metrics['compare']
    return (f'one turn in {_s(_experiment(metrics, "crank_turn_time_s"))} emulated / '
            f'{_s(_experiment(compare, "crank_turn_time_s"))} ideal hardware, crank-rate '
            f'variation (CV) {_g(_experiment(metrics, "crank_rate_cv"), 2)} / '
            f'{_g(_experiment(compare, "crank_rate_cv"), 2)}, grip force at most '
            f'{_g(_experiment(metrics, "handle_force_max_n"))} N / '
            f'{_g(_experiment(compare, "handle_force_max_n"))} N, |e_z| max '
            f'{_mm(_component(metrics, "z", "max_error"))}')


def _generic(metrics):
    text = _settles(metrics)
    compare = metrics.get('compare')
    if compare:
        text += f' ({compare["label"]}: {_settles(compare)})'
    return text


#: How each scenario's numbers are said (metrics -> text).
MEASURED = {
    'fig6_2': _joint_pd, 'fig6_3': _joint_pd, 'fig6_4': _joint_pd,
    'fig6_5': _cartesian, 'fig6_6': _line,
    'fig6_7': _circle, 'fig6_7_r015': _circle, 'fig6_7_r035': _circle,
    'fig6_10': _adaptive, 'fig6_11': _adaptive, 'fig6_12': _adaptive, 'fig6_13': _adaptive,
    'fig7_2': _joint_experiment, 'fig7_7': _joint_experiment, 'fig7_8': _joint_experiment,
    'fig7_6': _crank, 'fig7_8_computed_torque': _versus,
}


# --- the gallery -------------------------------------------------------------------------

def scenario_names(directory=None):
    """The shipped ``fig*`` scenarios (of ``directory``, default :data:`SCENARIO_DIR`).

    In the thesis's order: chapter, figure, variant.
    """
    directory = SCENARIO_DIR if directory is None else directory
    names = [os.path.splitext(os.path.basename(path))[0]
             for path in glob.glob(os.path.join(directory, 'fig*.yaml'))]

    def order(name):
        match = _NAME.match(name)
        return (int(match.group(1)), int(match.group(2)), match.group(3)) if match else (
            99, 99, name)

    return sorted(names, key=order)


def image_name(name, figure):
    """File name of scenario ``name``'s ``figure`` in the gallery (``fig6_2_response.png``)."""
    return f'{name}_{figure}'


def figures_shown(name, available):
    """The figures of ``available`` the gallery shows for scenario ``name``."""
    wanted = FIGURES.get(name)
    if wanted is None:
        wanted = ('response.png',) + tuple(
            figure for figure in ('crank.png', 'cup_tilt.png') if figure in available)
    return [figure for figure in wanted if figure in available]


def quoted_metrics(metrics):
    """The part of a run's ``metrics.json`` the gallery keeps (no wall-clock timings)."""
    def section(values):
        run = values['run']
        keys = ('effort_saturation_fraction', 'lyapunov_max_increase', 'max_abs_torque_nm',
                'adaptive_change', 'experiment')
        return {'components': values['components'], 'run': {key: run.get(key) for key in keys}}

    kept = section(metrics)
    kept['description'] = metrics['scenario']['description']
    kept['passed'] = metrics['pass']['passed']
    if 'compare' in metrics:
        kept['compare'] = dict(label=metrics['compare']['label'], **section(metrics['compare']))
    return kept


def _sentence(text):
    text = text.strip()
    return text[:1].upper() + text[1:]


def row(name, metrics, images):
    """One gallery table row: thesis figure | our figures | thesis claim, our numbers."""
    figure = thesis_figure(name, metrics.get('description', '')) or name
    thesis = THESIS.get(name) or metrics.get('description', '').split(':', 1)[-1]
    measure = MEASURED.get(name, _generic)
    cells = ' '.join(f'<img src="docs/gallery/{image}" width="420" alt="{figure}, {name}">'
                     for image in images)
    text = f'Thesis: {_sentence(thesis)}. We measured: {measure(metrics)}.'
    cell = text.replace('|', r'\|')  # a literal | in a table cell (|e|)
    return f'| {figure} (`{name}`) | {cells} | {cell} |'


def markdown(gallery):
    """The README's gallery section body from ``docs/gallery/metrics.json`` (a mapping).

    Args:
        gallery: ``{'scenarios': {name: {'images': [...], 'metrics': quoted}}}``.
    """
    lines = [BEGIN, '', '| figure | ours | the thesis reported; we measured |', '|---|---|---|']
    for name in scenario_names():
        entry = gallery['scenarios'].get(name)
        if entry is None:
            lines.append(f'| {thesis_figure(name) or name} (`{name}`) | not drawn yet | '
                         'Regenerate the gallery. |')
            continue
        lines.append(row(name, entry['metrics'], entry['images']))
    lines += ['', END]
    return '\n'.join(lines)


def readme_section(text):
    """The gallery part of a README text (from BEGIN to END), or None."""
    start = text.find(BEGIN)
    end = text.find(END)
    if start < 0 or end < start:
        return None
    return text[start:end + len(END)]


def write_readme(gallery, path=README):
    """Replace the README's gallery part with :func:`markdown` of ``gallery``."""
    with open(path, encoding='utf-8') as stream:
        text = stream.read()
    old = readme_section(text)
    if old is None:
        raise ValueError(f'{path} has no gallery markers {BEGIN!r} ... {END!r}')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(text.replace(old, markdown(gallery)))


def save_small(figure, path):
    """Write ``figure`` at :data:`DPI` as a PNG of :data:`COLOURS` palette colours (~60 KB)."""
    from PIL import Image

    buffer = io.BytesIO()
    figure.savefig(buffer, format='png', dpi=DPI)
    buffer.seek(0)
    with Image.open(buffer) as image:
        palette = image.convert('RGB').quantize(colors=COLOURS,
                                                method=Image.Quantize.MEDIANCUT)
        palette.save(path, optimize=True)


def draw(name, run_dir, out_dir=GALLERY_DIR):
    """Run (or reuse) scenario ``name``, redraw its figures, write its gallery images.

    A run directory holding ``series.npz`` (and the comparison's series) is
    reused: metrics and figures are computed again from the series, so the
    gallery follows the current analysis; otherwise the scenario is run in process.

    Returns:
        dict: ``{'images': [...], 'metrics': quoted_metrics(...)}``.
    """
    from takegaki_control.analysis import TimeSeries, write_run_outputs
    from takegaki_control.analysis.figures import figures_of
    from takegaki_control.analysis.run_outputs import figure_inputs
    from takegaki_control.runners.inprocess_runner import run_scenario_inprocess
    from takegaki_control.runners.scenario import Scenario

    path = os.path.join(SCENARIO_DIR, f'{name}.yaml')
    scenario = Scenario.from_file(path)
    series_path = os.path.join(run_dir, 'series.npz')
    fresh = not os.path.isfile(series_path)
    if fresh:
        metrics = run_scenario_inprocess(path, run_dir)
    series = TimeSeries.load(series_path)
    compare_series = None
    if scenario.compare is not None:
        compare_series = TimeSeries.load(
            os.path.join(run_dir, f'series_{scenario.compare_label}.npz'))
    if not fresh:
        metrics = write_run_outputs(series, run_dir, scenario, compare_series)
    inputs = figure_inputs(series, metrics, scenario, compare_series)
    available = dict(figures_of(*inputs))
    os.makedirs(out_dir, exist_ok=True)
    images = []
    for figure in figures_shown(name, available):
        image = image_name(name, figure)
        save_small(available[figure](), os.path.join(out_dir, image))
        images.append(image)
    return {'images': images, 'metrics': quoted_metrics(metrics)}


def main(args=None):
    """Regenerate the gallery: ``python -m takegaki_control.runners.gallery [NAME ...]``."""
    parser = argparse.ArgumentParser(prog='gallery', description=__doc__.splitlines()[0])
    parser.add_argument('names', nargs='*', help='scenarios to (re)draw (default: every fig*)')
    parser.add_argument('--runs', default=os.path.join(ROOT, 'runs', 'gallery'),
                        help='run directories, one per scenario (reused if they hold a series)')
    parser.add_argument('--out', default=GALLERY_DIR, help='where the images go')
    parser.add_argument('--readme', default=README, help='README whose gallery part is rewritten')
    parser.add_argument('--text-only', action='store_true',
                        help='only rewrite the README part from docs/gallery/metrics.json')
    arguments = parser.parse_args(args)
    names = [] if arguments.text_only else arguments.names or scenario_names()
    metrics_path = os.path.join(arguments.out, METRICS_FILE)
    gallery = {'scenarios': {}}
    if os.path.isfile(metrics_path):
        with open(metrics_path, encoding='utf-8') as stream:
            gallery = json.load(stream)
    for name in names:
        entry = draw(name, os.path.join(arguments.runs, name), arguments.out)
        for image in gallery['scenarios'].get(name, {}).get('images', []):
            if image not in entry['images']:
                os.remove(os.path.join(arguments.out, image))
        gallery['scenarios'][name] = entry
        print(f'{name}: {", ".join(entry["images"])}', flush=True)
    shipped = set(scenario_names())
    for name in set(gallery['scenarios']) - shipped:  # a scenario that is no more
        for image in gallery['scenarios'].pop(name)['images']:
            if os.path.isfile(os.path.join(arguments.out, image)):
                os.remove(os.path.join(arguments.out, image))
    gallery['scenarios'] = dict(sorted(gallery['scenarios'].items()))
    with open(metrics_path, 'w', encoding='utf-8') as stream:
        json.dump(gallery, stream, indent=1, sort_keys=True, allow_nan=False)
        stream.write('\n')
    write_readme(gallery, arguments.readme)
    return 0


if __name__ == '__main__':
    sys.exit(main())
