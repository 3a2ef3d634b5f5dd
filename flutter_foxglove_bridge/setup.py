from setuptools import find_packages, setup

package_name = 'flutter_foxglove_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/layouts', ['layouts/flutter_str.json']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flutter-str maintainers',
    maintainer_email='maintainers@flutter-str.dev',
    description='Live view of flutter-str in Foxglove: a Foxglove WebSocket bridge forwarding '
    'raw CDR, services and parameters.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'foxglove_bridge = flutter_foxglove_bridge.bridge_node:main',
        ],
    },
)
