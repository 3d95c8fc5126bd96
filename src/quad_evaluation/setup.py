"""ament_python package quad_evaluation: summaries, reports, scenarios, comparisons."""
from setuptools import find_packages, setup

PACKAGE = 'quad_evaluation'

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
    description='Flight summaries, reports, plots, scenario harnesses, planner comparison',
    license='Apache-2.0',
)
