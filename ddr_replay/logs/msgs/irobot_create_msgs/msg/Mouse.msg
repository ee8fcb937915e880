# Optical mouse integrated displacement (m).
std_msgs/Header header
float32 integrated_x
float32 integrated_y
uint32 frame_id
uint8 last_squal
