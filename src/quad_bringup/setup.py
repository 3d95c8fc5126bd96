"""ament_python package quad_bringup: launcher, graphs, config, flight runner, quad command."""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'quad_bringup'


def config_files():
    """data_files entries for the top-level config/ folder (reached through the config link)."""
    entries = {}
    for path in sorted(glob('config/**/*', recursive=True)):
        if os.path.isfile(path) and not path.endswith('~'):
            entries.setdefault(os.path.join('share', PACKAGE, os.path.dirname(path)),
                               []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *config_files(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad stack team',
    maintainer_email='quad-stack@example.com',
    description='Launcher, graph files, composition, config, the flight runner, the quad command',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad = quad_bringup.commands.main:main',
            'quad_traffic = quad_bringup.traffic_node:main',
            'quad_topic_monitor = quad_bringup.monitor_node:main',
            'quad_composed = quad_bringup.composed:main',
        ],
    },
)
