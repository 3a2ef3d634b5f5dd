# The supervisor's view of the loop after it handled one sensor sample, published once per
# sample. Telemetry, and in lockstep the plant's second gate: it produces y_{t+1} only once the
# command and the supervisor status answering y_t are both in, so the supervisor's decisions
# land on the same samples in every run.

std_msgs/Header header

# Sensor sample this status follows (= ModalSensorSample.sequence).
uint64 sample_index

# Loop health, diagnostic_msgs/DiagnosticStatus levels: 0 OK, 1 WARN, 2 ERROR.
uint8 health

# Rms y over the watch window [g] and the share of saturated commands over it [-].
float64 rms_y
float64 saturation_fraction

# True once commands stopped arriving (controller lost).
bool controller_lost

# True once the stores release has been commanded.
bool stores_released

# Sample from which the adaptive mode was requested; -1 while not requested.
int64 mode_switch_sample

# Sender, counter and tag (docs/security.md); checked by every receiver in a secured run.
Authentication auth
