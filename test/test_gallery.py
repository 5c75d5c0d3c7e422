"""The README's gallery: every fig scenario shown, only files that exist, numbers from metrics.

The gallery section of README.md is written by ``scripts/gallery.sh`` from
``docs/gallery/metrics.json``; these tests keep the README, the images and
those metrics in step, and check that the sentences are formatted from the
metrics rather than typed in.
"""

import copy
import json
import os
import re

from conftest import ROOT
import numpy as np
from takegaki_control.analysis import TimeSeries
from takegaki_control.runners import gallery
from takegaki_control.runners.scenario import Scenario

README = os.path.join(ROOT, 'README.md')
GALLERY = os.path.join(ROOT, 'docs', 'gallery')
IMAGE = re.compile(r'<img src="([^"]+)"|!\[[^\]]*\]\(([^)]+)\)')
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
MAX_IMAGE_BYTES = 150_000
MAX_TOTAL_BYTES = 3_000_000


def _section():
    with open(README, encoding='utf-8') as stream:
        section = gallery.readme_section(stream.read())
    assert section is not None, 'README.md has no gallery markers'
    return section


def _quoted():
    with open(os.path.join(GALLERY, gallery.METRICS_FILE), encoding='utf-8') as stream:
        return json.load(stream)


def test_the_gallery_is_a_section_after_the_usage_parts():
    """README: '## Gallery' comes after 'Using the installed package' and holds the markers."""
    with open(README, encoding='utf-8') as stream:
        text = stream.read()
    heading = text.index('\n## Gallery')
    assert text.index('\n## Using the installed package') < heading
    assert heading < text.index(gallery.BEGIN) < text.index(gallery.END)
    assert text.index(gallery.END) < text.index('\n## ', heading + 1)


def test_readme_gallery_references_only_files_that_exist_and_are_small():
    """Each image the gallery shows is a PNG under docs/gallery/ of at most 150 KB; all < 3 MB."""
    images = [a or b for a, b in IMAGE.findall(_section())]
    assert images
    for image in images:
        assert image.startswith('docs/gallery/'), image
        path = os.path.join(ROOT, image)
        assert os.path.isfile(path), f'the gallery shows {image}, which does not exist'
        with open(path, 'rb') as stream:
            assert stream.read(8) == PNG_SIGNATURE, image
        assert os.path.getsize(path) <= MAX_IMAGE_BYTES, image
    total = sum(os.path.getsize(os.path.join(GALLERY, name)) for name in os.listdir(GALLERY))
    assert total < MAX_TOTAL_BYTES
    shown = {os.path.basename(image) for image in images}
    unused = {name for name in os.listdir(GALLERY) if name.endswith('.png')} - shown
    assert not unused, f'docs/gallery holds images the README does not show: {unused}'


def test_every_shipped_fig_scenario_appears_in_the_gallery():
    """Each config/scenarios/fig*.yaml has a drawn row (images, thesis claim, our numbers)."""
    section = _section()
    quoted = _quoted()['scenarios']
    names = gallery.scenario_names()
    assert len(names) >= 16
    for name in names:
        rows = [line for line in section.splitlines() if f'(`{name}`)' in line]
        assert len(rows) == 1, name
        assert name in quoted, f'{name} is not in docs/gallery/metrics.json: run the gallery'
        assert 'not drawn yet' not in rows[0], name
        assert 'Thesis: ' in rows[0] and 'We measured: ' in rows[0], name
        for image in quoted[name]['images']:
            assert f'docs/gallery/{image}' in rows[0], (name, image)


def test_the_readme_gallery_is_what_the_metrics_say():
    """The README's gallery part is exactly what docs/gallery/metrics.json formats to."""
    assert _section() == gallery.markdown(_quoted())


def test_the_sentences_are_formatted_from_the_metrics():
    """Change a metric and the sentence changes with it (fig7_6 turn time, fig6_5 overshoot)."""
    quoted = _quoted()['scenarios']
    crank = copy.deepcopy(quoted['fig7_6']['metrics'])
    turn_s = crank['run']['experiment']['crank_turn_time_s']
    assert f'one turn in {turn_s:.2f} s' in gallery.MEASURED['fig7_6'](crank)
    crank['run']['experiment']['crank_turn_time_s'] = 17.25
    assert 'one turn in 17.25 s' in gallery.MEASURED['fig7_6'](crank)
    crank['run']['experiment']['crank_turn_time_s'] = None
    assert 'one turn in never' in gallery.MEASURED['fig7_6'](crank)
    cartesian = copy.deepcopy(quoted['fig6_5']['metrics'])
    cartesian['components']['x']['overshoot'] = 0.125
    assert 'overshoot x 12 %' in gallery.MEASURED['fig6_5'](cartesian)
    cartesian['components']['y']['settling_time_s'] = None
    assert 'y never settles' in gallery.MEASURED['fig6_5'](cartesian)


def test_a_comparison_is_said_with_its_label():
    """_versus (fig7_8_computed_torque): both runs' RMS and |e(T)|, the comparison named."""
    metrics = copy.deepcopy(_quoted()['scenarios']['fig7_8']['metrics'])
    metrics['compare']['label'] = 'computed_torque'
    metrics['run']['experiment']['rms_error_norm'] = 0.073
    metrics['compare']['run']['experiment']['rms_error_norm'] = 0.683
    text = gallery.MEASURED['fig7_8_computed_torque'](metrics)
    assert text.startswith('RMS error 0.073 rad against 0.683 rad with computed torque')


def test_scenarios_come_in_the_thesis_order():
    """fig6_2 … fig6_7, its variants, fig6_10 … fig6_13, then Chapter 7."""
    names = gallery.scenario_names()
    assert names.index('fig6_7') < names.index('fig6_7_r015') < names.index('fig6_10')
    assert names.index('fig6_13') < names.index('fig7_2')
    assert names[0] == 'fig6_2'


def test_new_scenarios_show_their_experiment_figure():
    """A scenario without a FIGURES entry shows its response, and its crank or cup figure."""
    available = {'summary.png': 0, 'response.png': 0, 'cup_tilt.png': 0}
    assert gallery.figures_shown('fig7_4', available) == ['response.png', 'cup_tilt.png']
    assert gallery.figures_shown('fig7_6', {'crank.png': 0, 'xy_trace.png': 0}) == [
        'crank.png', 'xy_trace.png']
    assert gallery.figures_shown('fig6_2', {'response.png': 0}) == ['response.png']


def test_a_run_directory_with_a_series_is_reused_and_drawn_small(tmp_path):
    """draw(): a run's series.npz is analysed again (no new run) and its figure written small."""
    scenario = Scenario.from_file(os.path.join(gallery.SCENARIO_DIR, 'fig6_5.yaml'))
    model = scenario.model
    count = 200
    q = scenario.initial_positions + np.linspace(0.0, 0.2, count)[:, None]
    from takegaki_control.task import TaskSpace
    task = TaskSpace.from_spec(model, scenario.servo.system)
    y = np.array([task.evaluate(model.kinematics(row))[0] for row in q])
    series = TimeSeries({'t_s': np.arange(count) * 0.01, 'q': q, 'y': y,
                         'y_ref': np.repeat(y[-1:], count, axis=0),
                         'torque': np.zeros((count, model.dof))},
                        task.names, model.joint_names, {'scenario': 'fig6_5'})
    run_dir = tmp_path / 'run'
    run_dir.mkdir()
    series.save(str(run_dir / 'series.npz'))
    entry = gallery.draw('fig6_5', str(run_dir), str(tmp_path / 'gallery'))
    assert entry['images'] == ['fig6_5_response.png']
    path = tmp_path / 'gallery' / 'fig6_5_response.png'
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert 5000 < path.stat().st_size <= MAX_IMAGE_BYTES
    with open(run_dir / 'metrics.json') as stream:
        metrics = json.load(stream)
    assert entry['metrics']['components'] == metrics['components']
    assert 'inprocess' not in metrics  # analysed from the series, not run again
