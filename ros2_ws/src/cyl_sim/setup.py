from glob import glob

from setuptools import find_packages, setup


package_name = 'cyl_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['scenarios/*.yaml', 'parameters/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='cyl workbench maintainers',
    maintainer_email='maintainers@cyl-workbench.invalid',
    description='Cylindrical manipulator plant, trajectories and scenarios.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = cyl_sim.plant_node:main',
            'trajectory = cyl_sim.trajectory_node:main',
        ],
    },
)
