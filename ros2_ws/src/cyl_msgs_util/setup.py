from glob import glob

from setuptools import find_packages, setup


package_name = 'cyl_msgs_util'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['parameters/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='cyl workbench maintainers',
    maintainer_email='maintainers@cyl-workbench.invalid',
    description='Message conversions and rosbag2-compatible MCAP recording and replay.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = cyl_msgs_util.recorder_node:main',
            'player = cyl_msgs_util.player_node:main',
            'foxglove_bridge = cyl_msgs_util.foxglove_bridge:main',
        ],
    },
)
