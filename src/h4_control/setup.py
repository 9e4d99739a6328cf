from glob import glob

from setuptools import find_packages, setup

package_name = 'h4_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed', 'operator/panel/static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The workspace's config/ (robot design, node parameters, the Fast DDS profile).
        ('share/' + package_name + '/config', [*glob('config/*.yaml'), 'config/fastdds.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'numba', 'PyYAML'],
    zip_safe=True,
    maintainer='h4 developers',
    maintainer_email='h4@example.org',
    description='Controller, simulated drive, operator and recorder nodes of the H4 robot.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'drive = h4_control.ros.nodes.entry:drive',
            'controller = h4_control.ros.nodes.entry:controller',
            'operator = h4_control.ros.nodes.operator:main',
            'recorder = h4_control.ros.nodes.entry:recorder',
            'player = h4_control.ros.nodes.entry:player',
            'heartbeat = h4_control.ros.nodes.entry:heartbeat',
            'panel = h4_control.ros.nodes.entry:panel',
            'markers = h4_control.ros.nodes.markers:main',
            'h4 = h4_control.operator.cli:main',
        ],
    },
)
