from setuptools import find_packages, setup

package_name = 'h4_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML'],
    zip_safe=True,
    maintainer='h4 developers',
    maintainer_email='h4@example.org',
    description='Controller, simulated drive, operator and recorder nodes of the H4 robot.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'heartbeat = h4_control.nodes.heartbeat:main',
        ],
    },
)
