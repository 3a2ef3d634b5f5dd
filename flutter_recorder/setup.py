from setuptools import find_packages, setup

package_name = 'flutter_recorder'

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
    description='Flight recorder of flutter-str: rosbag2-compatible MCAP recording, recovery, bag info, playback, re-drive and analysis.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = flutter_recorder.recorder_node:main',
            'bag_info = flutter_recorder.info:main',
            'bag_recover = flutter_recorder.recover:main',
            'bag_play = flutter_recorder.player:main',
        ],
    },
)
