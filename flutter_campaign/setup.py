from pathlib import Path

from setuptools import find_packages, setup

package_name = 'flutter_campaign'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (
            'share/' + package_name + '/campaigns',
            [str(p) for p in sorted(Path('campaigns').glob('*.yaml'))],
        ),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flutter-str maintainers',
    maintainer_email='maintainers@flutter-str.dev',
    description='Flight-envelope campaigns of flutter-str: factors and controllers from a campaign file, runs distributed with Dask, rows written incrementally to Parquet, resumable.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'campaign = flutter_campaign.cli:main',
        ],
    },
)
