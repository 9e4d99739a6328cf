from glob import glob

from setuptools import find_packages, setup

package_name = 'h4_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='h4 developers',
    maintainer_email='h4@example.org',
    description='Launch file and stand-alone launcher of the H4 node graph.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'launch = h4_bringup.launcher:main',
        ],
    },
)
