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
