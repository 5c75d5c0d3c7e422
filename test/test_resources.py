"""Shipped files: one resolver, the source tree in development, else the ament index."""

import os
import shutil
import subprocess
import sys
import sysconfig

from conftest import ROOT
import pytest
from takegaki_control import resources
from takegaki_control.errors import ConfigError
from takegaki_control.resources import config_dir, resolve_path

PACKAGE = 'takegaki_control'


def _prefix(prefix, text):
    """An install prefix holding the package: ament index marker and config/urdf/si_4dof.urdf."""
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text('')
    urdf = prefix / 'share' / PACKAGE / 'config' / 'urdf' / 'si_4dof.urdf'
    urdf.parent.mkdir(parents=True, exist_ok=True)
    urdf.write_text(text)
    return str(urdf)


@pytest.fixture(scope='module')
def venv(tmp_path_factory):
    """A virtual environment with an installed copy of the package and its share directory.

    The copy is the package's code in the venv's site-packages (no source checkout
    beside it); its dependencies come from this interpreter's site-packages (a .pth).
    """
    root = tmp_path_factory.mktemp('venv')
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(root)], check=True,
                   timeout=120)
    python = str(root / 'bin' / 'python')
    code = 'import sysconfig; print(sysconfig.get_path("purelib"))'
    site = subprocess.run([python, '-c', code], check=True, capture_output=True, text=True,
                          timeout=60).stdout.strip()
    shutil.copytree(os.path.join(ROOT, PACKAGE), os.path.join(site, PACKAGE),
                    ignore=shutil.ignore_patterns('__pycache__'))
    with open(os.path.join(site, 'dependencies.pth'), 'w', encoding='utf-8') as stream:
        stream.write(sysconfig.get_paths()['purelib'] + '\n')
    _prefix(root, 'venv copy')
    return root


def _resolve_in(venv, ament_prefix_path, cwd):
    """(module file, resolved si_4dof.urdf) from the venv's installed copy."""
    environment = {key: value for key, value in os.environ.items()
                   if key not in ('PYTHONPATH', 'AMENT_PREFIX_PATH')}
    if ament_prefix_path is not None:
        environment['AMENT_PREFIX_PATH'] = os.pathsep.join(map(str, ament_prefix_path))
    code = ('import takegaki_control.resources as r; print(r.__file__); '
            "print(r.resolve_path('si_4dof.urdf', 'urdf'))")
    output = subprocess.run([str(venv / 'bin' / 'python'), '-c', code], env=environment,
                            cwd=str(cwd), capture_output=True, text=True, timeout=120)
    assert output.returncode == 0, output.stderr
    return output.stdout.split()


def test_an_overlay_shadows_a_venv_install(venv, tmp_path):
    """With AMENT_PREFIX_PATH = overlay:venv the venv's copy reads the overlay's config/.

    As ROS packages do (get_package_share_directory): the first prefix of the index
    with the package wins, whichever interpreter runs; the order reversed, the venv's.
    """
    overlay = _prefix(tmp_path / 'overlay', 'overlay copy')
    module, found = _resolve_in(venv, [tmp_path / 'overlay', venv], tmp_path)
    assert module.startswith(str(venv))                   # the installed copy ran
    assert found == overlay
    module, found = _resolve_in(venv, [venv, tmp_path / 'overlay'], tmp_path)
    assert found == str(venv / 'share' / PACKAGE / 'config' / 'urdf' / 'si_4dof.urdf')


def test_without_the_index_the_interpreter_prefix_is_used(venv, tmp_path):
    """AMENT_PREFIX_PATH unset (a venv without scripts/env.sh): the venv's own share/."""
    found = _resolve_in(venv, None, tmp_path)[1]
    assert found == str(venv / 'share' / PACKAGE / 'config' / 'urdf' / 'si_4dof.urdf')


def test_a_source_checkout_reads_its_own_config(tmp_path, monkeypatch):
    """Run from the source tree, shipped files are the checkout's, whatever the index says."""
    _prefix(tmp_path / 'overlay', 'overlay copy')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'overlay'))
    assert config_dir() == os.path.join(ROOT, 'config')
    source = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
    assert resolve_path('si_4dof.urdf', 'urdf') == source
    monkeypatch.setattr(resources, 'source_config_dir', lambda: None)
    assert resolve_path('si_4dof.urdf', 'urdf') == str(
        tmp_path / 'overlay' / 'share' / PACKAGE / 'config' / 'urdf' / 'si_4dof.urdf')


def test_resolve_path(tmp_path, monkeypatch):
    """A path that exists wins; else the shipped directories in order; else a reason."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'fig6_2.yaml').write_text('local')
    assert resolve_path('fig6_2.yaml', 'scenarios') == str(tmp_path / 'fig6_2.yaml')
    assert resolve_path('cacs_si.yaml', 'scenarios', 'params') == os.path.join(
        ROOT, 'config', 'params', 'cacs_si.yaml')
    with pytest.raises(ConfigError) as error:
        resolve_path('nothing.yaml', 'scenarios', 'params', field='config')
    assert error.value.field == 'config'
    assert 'config/scenarios or config/params' in error.value.reason
    with pytest.raises(ConfigError) as error:
        resolve_path('no_bag', field='bag')
    assert (error.value.field, error.value.reason) == ('bag', 'no such file or directory')
