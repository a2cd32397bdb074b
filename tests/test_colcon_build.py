"""colcon builds ros_ws as three ament_python packages and installs them completely.

The build runs once per module into tmp build/install/log bases (the source tree and
ros_ws/ stay untouched) with the colcon that lives in the project venv.
"""
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros_ws' / 'src'
COLCON = Path(sys.executable).parent / 'colcon'
PY_SITE = f'lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages'

PACKAGES = {
    'flexarm_sim': ['plant', 'flexarm-plant'],
    'flexarm_control': ['controller', 'flexarm-controller'],
    'flexarm_payload': ['search', 'flexarm-search', 'replay', 'flexarm-replay', 'plan', 'flexarm-plan',
                        'flexarm-mlcc', 'flexarm-study', 'flexarm-bound', 'flexarm-rig-to-bag', 'flexarm-validate',
                        'flexarm-identify'],
}

pytestmark = pytest.mark.slow


def _source_artifacts():
    """Build droppings colcon/setuptools could leave in the package source dirs."""
    found = set()
    for pkg in PACKAGES:
        d = REPO / pkg
        for pattern in ('*.egg-info', 'build', 'install', 'log', 'dist', '.eggs'):
            found.update(d.glob(pattern))
    return found


@pytest.fixture(scope='module')
def colcon_ws(tmp_path_factory, ros_env_factory):
    assert COLCON.exists(), f'colcon not found next to {sys.executable}; run `make venv`'
    ws = tmp_path_factory.mktemp('colcon_ws')
    env = ros_env_factory()
    before = _source_artifacts()
    cmd = [str(COLCON), '--log-base', str(ws / 'log'),  # global option: before the verb
           'build',
           '--base-paths', str(SRC),
           '--build-base', str(ws / 'build'),
           '--install-base', str(ws / 'install'),
           '--event-handlers', 'console_cohesion+']
    try:
        proc = subprocess.run(cmd, cwd=ws, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=600)
        (ws / 'colcon-build.out').write_text(proc.stdout)
        assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout[-6000:]}'
        leaked = sorted(str(p) for p in _source_artifacts() - before)
        (ws / 'leaked.txt').write_text('\n'.join(leaked))
        yield ws
    finally:
        # Whatever the build put into the source tree must not stay there.
        for leftover in _source_artifacts() - before:
            shutil.rmtree(leftover, ignore_errors=True)


def test_colcon_list_identifies_ament_python(ros_env):
    proc = subprocess.run([str(COLCON), '--log-base', os.devnull, 'list', '--base-paths', str(SRC)],
                          env=ros_env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    listed = {}
    for line in proc.stdout.splitlines():
        parts = line.split('\t')
        if len(parts) == 3:
            listed[parts[0]] = parts[2]
    for pkg in PACKAGES:
        # plain "(python)" here means package.xml failed to parse/validate
        assert listed.get(pkg) == '(ros.ament_python)', proc.stdout


def test_build_leaves_source_tree_clean(colcon_ws):
    # egg-info from `pip install -e` (the venv) is expected and gitignored; colcon itself
    # writes its egg-info into --build-base.
    for pkg in PACKAGES:
        assert (colcon_ws / 'build' / pkg / f'{pkg}.egg-info').is_dir()
    assert (colcon_ws / 'leaked.txt').read_text() == '', 'colcon build wrote into the source tree'


@pytest.mark.parametrize('pkg', sorted(PACKAGES))
def test_install_layout(colcon_ws, pkg):
    prefix = colcon_ws / 'install' / pkg
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
    assert marker.is_file(), f'missing ament index marker {marker}'
    assert (prefix / 'share' / pkg / 'package.xml').is_file()
    assert (prefix / PY_SITE / pkg / '__init__.py').is_file()
    for exe in PACKAGES[pkg]:
        path = prefix / 'lib' / pkg / exe
        assert path.is_file() and os.access(path, os.X_OK), f'missing executable {path}'
        shebang = path.read_text().splitlines()[0]
        assert shebang.startswith('#!') and 'python' in shebang, shebang
    # every config/*.yaml in the source is installed into share/<pkg>/config
    src_cfg = {p.name for p in (REPO / pkg / 'config').glob('*.yaml')}
    inst_cfg = {p.name for p in (prefix / 'share' / pkg / 'config').glob('*.yaml')}
    assert src_cfg == inst_cfg


def test_sim_config_installed(colcon_ws):
    cfg = colcon_ws / 'install' / 'flexarm_sim' / 'share' / 'flexarm_sim' / 'config'
    assert sorted(cfg.glob('*.yaml')), f'no config/*.yaml installed in {cfg}'


def test_fastdds_profile_installed_beside_the_graph_module(colcon_ws):
    package = colcon_ws / 'install' / 'flexarm_sim' / PY_SITE / 'flexarm_sim'
    assert (package / 'graph.py').is_file() and (package / 'fastdds_profile.xml').is_file()


def _installed_env(colcon_ws, ros_env_factory):
    """The environment ``source install/setup.bash`` gives: the packages' site folders first on
    PYTHONPATH, their prefixes on AMENT_PREFIX_PATH."""
    env = ros_env_factory()
    sites = [str(colcon_ws / 'install' / pkg / PY_SITE) for pkg in PACKAGES]
    env['PYTHONPATH'] = os.pathsep.join(sites + ([env['PYTHONPATH']] if env.get('PYTHONPATH') else []))
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(str(colcon_ws / 'install' / pkg) for pkg in PACKAGES)
    env['PATH'] = os.pathsep.join([str(Path(sys.executable).parent), env.get('PATH', '')])
    return env


def test_installed_package_shadows_editable(colcon_ws, ros_env_factory, tmp_path):
    env = _installed_env(colcon_ws, ros_env_factory)
    proc = subprocess.run([sys.executable, '-c', 'import flexarm_sim; print(flexarm_sim.__file__)'],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert str(colcon_ws / 'install') in proc.stdout, proc.stdout


@pytest.mark.ros
def test_installed_plant_starts(colcon_ws, ros_env_factory, tmp_path):
    exe = colcon_ws / 'install' / 'flexarm_sim' / 'lib' / 'flexarm_sim' / 'plant'
    env = _installed_env(colcon_ws, ros_env_factory)
    proc = subprocess.Popen([str(exe), '--ros-args', '-p', 'mode:=lockstep'],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines = []
    ready = threading.Event()

    def reader():
        for line in proc.stdout:
            lines.append(line)
            # CONTRACT: the plant node prints a line containing "plant ready" (stdout or
            # stderr) once it is up; the node author guarantees that.
            if 'plant ready' in line:
                ready.set()

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    try:
        # Pass as soon as "plant ready" appears; a node that is still alive after ~4 s
        # also passes, but we keep watching (up to 30 s) so a late crash still fails.
        start = time.monotonic()
        while not ready.is_set() and time.monotonic() - start < 30:
            if proc.poll() is not None:
                t.join(5)
                pytest.fail(f'installed plant exited with {proc.returncode} before '
                            f'"plant ready":\n{"".join(lines)[-6000:]}')
            ready.wait(0.2)
        assert ready.is_set() or (proc.poll() is None and time.monotonic() - start >= 4), \
            ''.join(lines)[-6000:]
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        t.join(5)


def _launch_constants(path: Path) -> dict:
    """The module-level literal constants of a launch file (read with ast: launch is not installed here)."""
    import ast
    tree = ast.parse(path.read_text())
    return {target.id: ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
            for target in node.targets if isinstance(target, ast.Name) and target.id.isupper()}


def test_launch_file_names_installed_executables_and_parameters(colcon_ws):
    install = colcon_ws / 'install'
    launch = install / 'flexarm_payload' / 'share' / 'flexarm_payload' / 'launch' / 'flexarm.launch.py'
    assert launch.is_file(), 'launch file not installed'
    constants = _launch_constants(launch)
    assert len(constants['NODES']) == 3
    for package, executable in constants['NODES']:
        exe = install / package / 'lib' / package / executable
        assert exe.is_file() and os.access(exe, os.X_OK), f'the launch file starts {exe}, which is not installed'
    params = install / 'flexarm_payload' / 'share' / 'flexarm_payload' / constants['PARAMS_FILE']
    assert params.is_file(), f'the launch file takes {params}, which is not installed'


def test_installed_demo_finds_its_parameters_file(colcon_ws, ros_env_factory, tmp_path):
    env = _installed_env(colcon_ws, ros_env_factory)
    code = 'from flexarm_payload.demo import params_file; print(params_file())'
    proc = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(colcon_ws / 'install' / 'flexarm_payload' / 'share' / 'flexarm_payload'
                                      / 'config' / 'demo.yaml')
