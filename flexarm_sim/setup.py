from glob import glob

from setuptools import find_packages, setup

package_name = 'flexarm_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flexarm developers',
    maintainer_email='dev@flexarm.invalid',
    description='Flexible-link robot arm plant simulator (ROS 2 node).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant = flexarm_sim.plant_node:main',
            'flexarm-plant = flexarm_sim.plant_node:main',
        ],
    },
)
