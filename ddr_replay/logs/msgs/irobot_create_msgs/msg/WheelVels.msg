# Wheel angular velocities (rad/s).
std_msgs/Header header
float32 velocity_left
float32 velocity_right
