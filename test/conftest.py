"""Test-wide setup: DDS stays on loopback and every test run gets its own domain."""

import os

# Set before anything imports rclpy; subprocesses started by tests inherit both.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 90 + 10))
os.environ.setdefault('MPLBACKEND', 'Agg')
# As the CLI and the nodes run: 22 x 22 matrices gain nothing from BLAS threads.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
