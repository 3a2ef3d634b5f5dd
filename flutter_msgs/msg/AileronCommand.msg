# Outboard-aileron command computed by the STR from one sensor sample. With the one-sample
# control delay of the design model (k = 1), the command that answers y_t acts from y_{t+1} on.

uint8 MODE_OPEN_LOOP = 0   # controller output held at zero (u = 0)
uint8 MODE_FIXED_GAIN = 1  # constant-gain GMV law designed on the nominal model (eq. 2.11)
uint8 MODE_ADAPTIVE = 2    # self-tuning: RLS-estimated gains (eqs. 2.24-2.28)

# stamp: when the command was computed (node clock; sim time under lockstep).
std_msgs/Header header

# Stamp and sequence of the ModalSensorSample this command answers.
builtin_interfaces/Time sample_stamp
uint64 sample_sequence

# Deflection the control law asked for, before the actuator limit [rad].
float64 commanded
# Deflection after the +/- actuator limit [rad]; this is what the plant applies and what
# enters the STR's regressor. Unless the plant missed its deadline for this answer: it then
# held its previous command, and says so in PlantStatus (holding_command, applied_command),
# which the STR writes into its regressor instead.
float64 applied
# True when |commanded| exceeded the actuator limit, so applied = +/- limit.
bool saturated

# Controller mode that produced this command (MODE_* above).
uint8 mode

# True when the STR's health monitor has the law on its fallback (the last known-good
# theta) instead of the current estimate; see StrState.health.
bool fallback

# Sender, counter and tag (docs/security.md); checked by every receiver in a secured run.
Authentication auth
