"""ament_python package quad_estimation: EKF state estimation"""
from setuptools import find_packages, setup

PACKAGE = 'quad_estimation'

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
    description='EKF state estimation',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad_ekf = quad_estimation.ekf_node:main',
        ],
    },
)
