"""Session-wide ROS 2 environment for the flexarm test suite.

The module-level block below runs when pytest loads this conftest, i.e. before any
test module (and therefore rclpy) is imported, so every rclpy context created in
this process and every node subprocess spawned with ``ros_env`` stays on loopback
and on a DDS domain of its own.
"""
import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _xdist_worker_index() -> int | None:
    """0, 1, ... in a pytest-xdist worker (PYTEST_XDIST_WORKER = gw0, gw1, ...), else None."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    return int(worker[2:]) if worker.startswith('gw') and worker[2:].isdigit() else None


def _test_domain_id() -> str:
    """FLEXARM_TEST_DOMAIN_ID (plus the xdist worker index, so parallel workers never share a
    domain), else 100..199 from the pid (of the xdist controller plus the worker index)."""
    worker = _xdist_worker_index()
    explicit = os.environ.get('FLEXARM_TEST_DOMAIN_ID')
    if explicit:
        return str(int(explicit) + (worker or 0))
    # 100..199, distinct per pytest run (and per worker of one run), away from the demo's 42.
    if worker is None:
        return str(100 + os.getpid() % 100)
    return str(100 + (os.getppid() + worker) % 100)


def _apply_ros_env(env) -> None:
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = TEST_DOMAIN_ID


TEST_DOMAIN_ID = _test_domain_id()
_apply_ros_env(os.environ)

if 'rclpy' in sys.modules:  # pragma: no cover - would mean the env came too late
    raise RuntimeError('rclpy was imported before tests/conftest.py set the ROS env')


@pytest.fixture(scope='session', autouse=True)
def _ros_test_environment():
    """Keep the per-run ROS environment in force for the whole session."""
    _apply_ros_env(os.environ)
    yield TEST_DOMAIN_ID


def make_ros_env(**overrides) -> dict:
    """A fresh copy of os.environ for subprocess.Popen of node processes.

    Loopback-only discovery, this run's ROS_DOMAIN_ID, unbuffered output, and without
    ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` (the child python must run the ros-wheels
    bootstrapper itself, which sets up LD_LIBRARY_PATH).
    """
    env = dict(os.environ)
    _apply_ros_env(env)
    env['PYTHONUNBUFFERED'] = '1'
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env.update(overrides)
    return env


@pytest.fixture(scope='session')
def ros_env_factory():
    """Session-scoped: call it (optionally with overrides) to get a fresh env dict."""
    return make_ros_env


@pytest.fixture
def ros_env():
    """Env dict for subprocess.Popen of node processes (see make_ros_env)."""
    return make_ros_env()


@pytest.fixture(scope='session')
def repo_root() -> Path:
    return REPO_ROOT


def _plain(value):
    """``value`` with numpy scalars and arrays as Python floats, ints and lists, tuples as lists
    (recursively)."""
    if isinstance(value, dict):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, 'tolist'):  # numpy scalar or array
        return value.tolist()
    return value


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """record_property values as plain Python values: a pytest-xdist worker sends each report to
    the controller with execnet, which cannot serialise numpy types (the worker would crash)."""
    report = yield
    report.user_properties = [(name, _plain(value)) for name, value in report.user_properties]
    return report
