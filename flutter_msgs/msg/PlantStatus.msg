# Timing and health of the plant's control loop, published by the plant once per second and
# whenever a deadline miss happens.

std_msgs/Header header

# Sample index of the last sensor sample published.
uint64 sample_index

# Samples for which the answering command had not arrived in time (the plant then held the
# previous command) [count, cumulative].
uint64 deadline_misses

# Commands received that answered an older sample than expected (late arrivals) [count].
uint64 late_commands

# True while the plant holds the last command because commands stopped arriving.
bool holding_command

# Action taken while no commands arrive: "hold" (keep the last applied command) or "zero".
string loss_action

# The command the plant is applying now [rad].
float64 applied_command
