from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'pneumatic_servo_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob(os.path.join('config', '*.yaml'))
         + glob(os.path.join('config', '*.csv'))),
        (os.path.join('share', package_name, 'docs'), glob(os.path.join('docs', '*.md'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Pneumatic servo maintainers',
    maintainer_email='maintainers@pneumatic-servo.org',
    description=(
        'Plant side of the pneumatic position servo: plant models (linear eq. 2 and nonlinear '
        'rig), the plant simulator node, and the rig driver node with its hardware-in-the-loop '
        'emulator.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant_simulator = pneumatic_servo_sim.plant_node:main',
            'identify_plant = pneumatic_servo_sim.identify:main',
            'rig_driver = pneumatic_servo_sim.hardware_node:main',
            'hil_emulator = pneumatic_servo_sim.hil_emulator:main',
        ],
    },
)
