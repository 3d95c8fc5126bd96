"""ament_python package quad_bag: rosbag2-compatible MCAP bags, recorder and player."""
from setuptools import find_packages, setup

PACKAGE = 'quad_bag'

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
    description='rosbag2-compatible MCAP bags: reader, writer, recorder and player',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad_recorder = quad_bag.recorder_node:main',
            'quad_player = quad_bag.player_node:main',
        ],
    },
)
