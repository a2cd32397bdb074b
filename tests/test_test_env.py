"""The suite's own ROS environment (tests/conftest.py) is in force."""
import os
import time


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


def test_the_probe_keeps_spinning_while_the_test_destroys_its_entities():
    """A publisher destroyed from the test thread while the probe's executor builds its wait set
    raised InvalidHandle in the spin thread, which died: every later service call of the module's
    probe went unanswered (seen in CI after test_a_flood_of_commands_is_applied_in_full). The race
    is made certain here: a publisher's event handler destroyed while still among the node's
    waitables is what the executor's snapshot of them held."""
    import rclpy
    from rosgraph import Probe
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    probe = Probe("destroy_race_probe")
    try:
        probe.node.create_service(Trigger, "destroy_race_ping",
                                  lambda _req, res: setattr(res, "success", True) or res)
        pub = probe.node.create_publisher(Float64MultiArray, "destroy_race", 10)
        handler = pub.event_handlers[0]
        handler.destroy()            # destruction requested, still waited on by the executor
        time.sleep(0.3)              # several spins over the destroyed handler
        probe.node.remove_waitable(handler)   # as destroy_publisher does, after the snapshot
        assert probe._thread.is_alive()
        assert probe.call(Trigger, "destroy_race_ping", Trigger.Request(), timeout=5.0).success
        probe.node.add_waitable(handler)      # for destroy_publisher, which removes it again
        probe.node.destroy_publisher(pub)
    finally:
        probe.close()
        rclpy.try_shutdown()
