"""ament_python package quad_sim: Simulated quadcopter dynamics, sensors and lidar"""
from setuptools import find_packages, setup

PACKAGE = 'quad_sim'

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
    description='Simulated quadcopter dynamics, sensors and lidar',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad_sim_node = quad_sim.sim_node:main',
            'quad_scan_node = quad_sim.scan_node:main',
            'quad_fault_injector = quad_sim.fault_injector_node:main',
        ],
    },
)
