from setuptools import find_packages, setup

package_name = 'flutter_node_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_profile.xml', 'fastdds_profile_watch.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flutter-str maintainers',
    maintainer_email='maintainers@flutter-str.dev',
    description='ROS glue shared by the flutter-str nodes: topic names and QoS profiles, message conversions and the node entry idiom.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
