from setuptools import find_packages, setup

package_name = 'h4_kinematics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML'],
    zip_safe=True,
    maintainer='h4 developers',
    maintainer_email='h4@example.org',
    description='Geometric models of the H4 parallel robot (IK, Jacobians, FK, workspace).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'workspace_maps = h4_kinematics.workspace:main',
        ],
    },
)
