"""The suite's own ROS environment (tests/conftest.py) is in force."""
import os


def test_process_env_is_loopback_and_private_domain():
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    domain = int(os.environ['ROS_DOMAIN_ID'])
    if not os.environ.get('FLEXARM_TEST_DOMAIN_ID'):
        assert 100 <= domain <= 199


def test_ros_env_for_subprocesses(ros_env):
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert ros_env['ROS_DOMAIN_ID'] == os.environ['ROS_DOMAIN_ID']
    assert ros_env['PYTHONUNBUFFERED'] == '1'
    assert '_ROS_WHEELS_BOOTSTRAP_COMPLETE' not in ros_env
    ros_env['X_FLEXARM_MUTATE'] = '1'
    assert 'X_FLEXARM_MUTATE' not in os.environ


def test_parallel_workers_get_distinct_domains(monkeypatch):
    """Under pytest-xdist (make test runs two workers) each worker has a DDS domain of its own."""
    import conftest
    monkeypatch.setenv('FLEXARM_TEST_DOMAIN_ID', '71')
    domains = set()
    for worker in ('gw0', 'gw1', 'gw2'):
        monkeypatch.setenv('PYTEST_XDIST_WORKER', worker)
        domains.add(conftest._test_domain_id())
    assert domains == {'71', '72', '73'}
    monkeypatch.delenv('FLEXARM_TEST_DOMAIN_ID')
    domains = set()
    for worker in ('gw0', 'gw1'):
        monkeypatch.setenv('PYTEST_XDIST_WORKER', worker)
        domains.add(int(conftest._test_domain_id()))
    assert len(domains) == 2 and all(100 <= d <= 199 for d in domains)
    monkeypatch.delenv('PYTEST_XDIST_WORKER')
    assert conftest._test_domain_id() == str(100 + os.getpid() % 100)


def test_recorded_properties_reach_the_report_as_plain_python(record_property, request):
    """numpy values given to record_property are converted (execnet, which carries the reports of
    the xdist workers, cannot serialise numpy types)."""
    import numpy as np

    import conftest
    assert conftest._plain({"a": [np.float64(1.5), (np.int64(2), np.array([0.5, 1.0]))]}) == \
        {"a": [1.5, [2, [0.5, 1.0]]]}
    assert type(conftest._plain(np.float64(1.5))) is float
    record_property("x", [np.float64(0.25)])
