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

# Structural limit of the simulated wing: |y| beyond it means the wing has failed [g]
# (full-order plant: the same bound on the modal sensor). 0 = no limit.
float64 structural_limit
# True once |y| crossed structural_limit (or y became non-finite): the run is declared
# diverged at divergence_sample / divergence_time and the plant stops.
bool diverged
# Sample index and simulated time at which the run diverged; -1 and NaN while it has not.
int64 divergence_sample
float64 divergence_time

# The plant's own defence (docs/security.md), cumulative counts since the start:
# commands refused without acting on them: not authenticated (missing or bad tag, a sender
# other than the STR, a replayed or reordered counter), for a sample not yet published, a
# second command for the same sample, or not finite. A refused command is as a missing one:
# the plant holds or zeroes as for a deadline miss [count].
uint64 refused_commands
# Authenticated commands beyond the actuator limit, applied clamped to it [count].
uint64 clamped_commands
# Other control messages refused (stores release, supervisor status) [count].
uint64 refused_messages
