# The stores were released (or the release was commanded). Published by the supervisor and
# acted on by the plant (coefficients change) and the STR (starts the beta schedule).

uint8 SOURCE_SCHEDULE = 0  # scheduled in the scenario
uint8 SOURCE_REQUEST = 1   # requested through the release_stores service

std_msgs/Header header

# Sensor sample index from which the stores are gone: y_t for t >= sample_index comes from the
# released plant, and the STR starts its beta schedule at this sample. The supervisor sends the
# event ahead of this sample (its event_lead_samples), so lockstep runs stay deterministic.
uint64 sample_index

# What triggered it (SOURCE_* above).
uint8 source

# Free-text reason, for the flight log.
string reason

# Sender, counter and tag (docs/security.md); checked by every receiver in a secured run.
Authentication auth
