"""Thin rclpy nodes: estimator_node and replay_node (message -> floats -> core -> message)."""

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - before numpy's first import
