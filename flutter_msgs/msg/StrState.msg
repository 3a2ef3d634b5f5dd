# Internal state of the self-tuning regulator after one step, published as telemetry.

std_msgs/Header header

# Index t of the sensor sample this state follows (= ModalSensorSample.sequence).
uint64 sample_index

# Estimate theta_hat = [f0, f1, g1/g0_bar, g2/g0_bar] of eq. (2.25) [dimensionless gains:
# f0, f1 in rad per g scaled by g0_bar; see flutter_core.selftuner].
float64[4] theta

# Forgetting factor beta in (0, 1] used at this step [-]. Drops after stores release and
# recovers towards its nominal value (beta_p = 1 - 1/(p+1)).
float64 beta
# Samples since the last stores release (p of the beta schedule); -1 when no release yet.
int64 samples_since_release

# Summary of the RLS covariance P: its trace and its diagonal [units of theta squared].
float64 p_trace
float64[4] p_diagonal

# Prediction error of the modified performance output, phi~_t - x~_{t-1}' theta_hat_{t-1} [g].
float64 prediction_error

# True when the RLS update ran at this step (mode ADAPTIVE).
bool adaptation_enabled

# Controller mode (AileronCommand.MODE_* values).
uint8 mode

# Sensor samples dropped so far because they were non-finite or out of order.
uint64 rejected_samples

# Mode requests and stores-release events that arrived after their effective sample and were
# applied late (a lockstep run with late events is not reproducible) [count].
uint64 late_events
