# One action taken by the supervisor (the emulated flight-management side), for the log.

uint8 ACTION_STORES_RELEASE = 0   # commanded stores release
uint8 ACTION_MODE_SWITCH = 1      # switched the STR's controller mode
uint8 ACTION_DIVERGENCE = 2       # divergence watch raised (rms y growing or saturation)
uint8 ACTION_RECOVERED = 3        # divergence watch cleared
uint8 ACTION_CONTROLLER_LOST = 4  # no command from the STR within the timeout
uint8 ACTION_CONTROLLER_BACK = 5  # commands resumed
uint8 ACTION_STR_FALLBACK = 6     # the STR's health monitor put the law on its fallback
uint8 ACTION_STR_RESUMED = 7      # the STR took its estimate back (adaptation re-entered)
uint8 ACTION_DIVERGED = 8         # the plant crossed its structural limit: the run diverged
uint8 ACTION_INTRUSION = 9        # an unexpected publisher on a control topic, or refused
                                  # (unauthenticated) control messages; detail says which

std_msgs/Header header

# Sensor sample index when the action was taken.
uint64 sample_index

# ACTION_* above.
uint8 action

# Controller mode after the action, for ACTION_MODE_SWITCH (AileronCommand.MODE_*).
uint8 mode

# Human-readable detail.
string detail
