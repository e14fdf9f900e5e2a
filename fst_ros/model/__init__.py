"""The ROS-free numerics of fst_ros (Kuo, Huang & Chen, eq. 1-14)."""
