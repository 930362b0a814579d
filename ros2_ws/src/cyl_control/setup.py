from glob import glob

from setuptools import find_packages, setup


package_name = 'cyl_control'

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
    description='Robust, PID, FOPID and adaptive optimal controllers, offline engine and the cyl '
                'CLI.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'robust_controller = cyl_control.controller_node:robust_main',
            'pid_controller = cyl_control.controller_node:pid_main',
            'fopid_controller = cyl_control.controller_node:fopid_main',
            'adaptive_optimal_controller = cyl_control.controller_node:adaptive_optimal_main',
            'computed_torque_controller = cyl_control.controller_node:computed_torque_main',
            'controller_host = cyl_control.controller_node:host_main',
            'cyl = cyl_control.cli:main',
        ],
    },
)
