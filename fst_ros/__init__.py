"""fst_ros: a train on a floating slab track (Kuo, Huang & Chen), streamed over ROS 2."""

__version__ = "0.1.0"
