from setuptools import find_packages, setup

package_name = 'flutter_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flutter-str maintainers',
    maintainer_email='maintainers@flutter-str.dev',
    description='Offline analysis of flutter-str runs: metrics, the paper figures and a per-run report from bags, and re-drive of the STR core.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'analyze = flutter_analysis.cli:main',
            'redrive = flutter_analysis.redrive:main',
        ],
    },
)
