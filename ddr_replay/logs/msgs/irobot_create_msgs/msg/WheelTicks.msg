# Encoder ticks (508.8 per wheel revolution).
std_msgs/Header header
int32 ticks_left
int32 ticks_right
