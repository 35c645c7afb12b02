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
        (os.path.join('share', package_name, 'config'), glob(os.path.join('config', '*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Pneumatic servo maintainers',
    maintainer_email='maintainers@pneumatic-servo.org',
    description=(
        'Plant side of the pneumatic position servo: plant models (linear eq. 2 and nonlinear '
        'rig) and the plant simulator node.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant_simulator = pneumatic_servo_sim.plant_node:main',
            'identify_plant = pneumatic_servo_sim.identify:main',
        ],
    },
)
