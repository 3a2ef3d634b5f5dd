# The stores were released (or the release was commanded). Published by the supervisor and
# acted on by the plant (coefficients change) and the STR (starts the beta schedule).

uint8 SOURCE_SCHEDULE = 0  # scheduled in the scenario
uint8 SOURCE_REQUEST = 1   # requested through the release_stores service

std_msgs/Header header

# Sensor sample index at which the release takes effect (last sample seen by the supervisor).
uint64 sample_index

# What triggered it (SOURCE_* above).
uint8 source

# Free-text reason, for the flight log.
string reason
