"""Thin rclpy nodes: estimator_node and replay_node (message -> floats -> core -> message)."""
