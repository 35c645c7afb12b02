from setuptools import find_packages, setup

package_name = 'pneumatic_servo_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # The controller's presets are data files that load without ROS (schema/controller.py).
    package_data={package_name: ['schema/presets/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,  # the preset files are read from the installed package directory
    maintainer='Pneumatic servo maintainers',
    maintainer_email='maintainers@pneumatic-servo.org',
    description=(
        'Adaptive backstepping sliding-mode control (ABSMC) of a pneumatic position servo: '
        'pure numpy core, reference generator, controller and RMSE evaluator nodes.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'reference_generator = pneumatic_servo_control.reference_node:main',
            'absmc_controller = pneumatic_servo_control.controller_node:main',
            'rmse_evaluator = pneumatic_servo_control.evaluator_node:main',
        ],
    },
)
