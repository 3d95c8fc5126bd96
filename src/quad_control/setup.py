"""ament_python package quad_control: Cascaded flight controller and mission state machine"""
from setuptools import find_packages, setup

PACKAGE = 'quad_control'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad stack team',
    maintainer_email='quad-stack@example.com',
    description='Cascaded flight controller and mission state machine',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad_controller = quad_control.controller_node:main',
            'quad_mission = quad_control.mission_node:main',
        ],
    },
)
