from pathlib import Path

from setuptools import find_packages, setup

package_name = 'flutter_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (
            'share/' + package_name + '/scenarios',
            [str(p) for p in sorted(Path('scenarios').glob('*.yaml'))],
        ),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flutter-str maintainers',
    maintainer_email='maintainers@flutter-str.dev',
    description='Scenario files and the scenario runner of flutter-str (starts the node graph as separate processes).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'run_scenario = flutter_bringup.runner:main',
            'full_order_campaign = flutter_bringup.full_order_campaign:main',
            'make_keystore = flutter_bringup.keystore:main',
        ],
    },
)
