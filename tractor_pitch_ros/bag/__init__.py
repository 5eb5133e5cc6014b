"""rosbag2 I/O with rosbags and the input topic contract, shared by sim, analyze, replay, node."""
