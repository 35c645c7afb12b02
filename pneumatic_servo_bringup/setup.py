from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'pneumatic_servo_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'launch'), glob(os.path.join('launch', '*.py'))),
        (os.path.join('share', package_name, 'config'), glob(os.path.join('config', '*.yaml'))),
        (os.path.join('share', package_name, 'config'),
         glob(os.path.join('config', '*_layout.*'))),
        (os.path.join('share', package_name, 'config', 'sros2'),
         glob(os.path.join('config', 'sros2', '*.xml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Pneumatic servo maintainers',
    maintainer_email='maintainers@pneumatic-servo.org',
    description=(
        'Bringup of the pneumatic position servo: launch files, parameter presets, experiment '
        'runner and offline closed loop.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'run_experiment = pneumatic_servo_bringup.experiment:main',
            'run_rig = pneumatic_servo_bringup.rig:main',
            'record = pneumatic_servo_bringup.record_cli:main',
            'analyze = pneumatic_servo_bringup.analyze:main',
            'replay = pneumatic_servo_bringup.replay:main',
            'compare = pneumatic_servo_bringup.compare:main',
            'tune = pneumatic_servo_bringup.tune:main',
            'identify = pneumatic_servo_bringup.identify:main',
            'sweep = pneumatic_servo_bringup.sweep:main',
        ],
    },
)
