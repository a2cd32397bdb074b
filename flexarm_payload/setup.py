from glob import glob

from setuptools import find_packages, setup

package_name = 'flexarm_payload'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + package_name + '/config/studies', sorted(glob('config/studies/*.yaml'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flexarm developers',
    maintainer_email='dev@flexarm.invalid',
    description='Payload search, bag replay and demo tooling for the flexible-link robot arm (ROS 2 nodes).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'search = flexarm_payload.search_node:main',
            'flexarm-search = flexarm_payload.search_node:main',
            'replay = flexarm_payload.replay_node:main',
            'flexarm-replay = flexarm_payload.replay_node:main',
            'flexarm-mlcc = flexarm_payload.cli:mlcc_main',
            'study = flexarm_payload.study.cli:main',
            'flexarm-study = flexarm_payload.study.cli:main',
            'plan = flexarm_payload.planner.cli:main',
            'flexarm-plan = flexarm_payload.planner.cli:main',
            'flexarm-bound = flexarm_payload.planner.bound_cli:main',
            'flexarm-rig-to-bag = flexarm_payload.realarm.convert:main',
            'flexarm-validate = flexarm_payload.realarm.validate:main',
            'flexarm-identify = flexarm_payload.realarm.identify_cli:main',
        ],
    },
)
