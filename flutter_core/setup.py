from setuptools import find_packages, setup

package_name = 'flutter_core'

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
    description='ROS-free core of flutter-str: flutter models, GMV design, the self-tuning regulator and plant simulation (numpy/scipy only).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
