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

# Sensor samples dropped so far because they were out of order (duplicates, replays) [count].
uint64 rejected_samples

# Plausibility gate (flutter_core.plausibility): sensor samples so far that were non-finite,
# outside the physical range |y| <= y_limit, or moved faster than the rate bound [count]. A
# gated sample is answered with a command computed from the STR's one-step prediction of y in
# its place and never enters the estimator.
uint64 gated_samples
# True when the sample of this step was gated (its y was replaced by the prediction).
bool sample_gated

# Weight in (0, 1] the robust (Huber-type) RLS update gave this sample's prediction error;
# 1 = an ordinary least-squares update, smaller = the error was an outlier [-]. 0 when no
# update ran.
float64 update_weight
# Robust scale of the prediction error the Huber threshold is built on [g].
float64 error_scale

# Health monitor (flutter_core.str_health). HEALTH_OK: the law uses the estimate.
# HEALTH_FALLBACK: an implausible estimate, covariance, prediction error or implied closed-loop
# pole, or a failed update, took the law off the estimate onto the last known-good theta (the
# design theta0 when none is known yet); the estimator re-learns in the shadow and the law
# takes it back only after health_recovery_samples healthy updates in a row.
uint8 HEALTH_OK = 0
uint8 HEALTH_FALLBACK = 1
uint8 health
# Why the last fallback happened (REASON_*; REASON_NONE before any) and how many there were
# [count]. A number, not text, so the per-sample layout stays fixed (the text goes to
# /diagnostics).
uint8 REASON_NONE = 0
uint8 REASON_UPDATE_FAILED = 1      # the RLS update overflowed or went non-finite
uint8 REASON_THETA = 2              # |theta_i| beyond health_theta_limit
uint8 REASON_COVARIANCE = 3         # P non-finite or with a negative diagonal
uint8 REASON_PREDICTION_ERROR = 4   # |prediction error| beyond health_error_limit
uint8 REASON_IMPLIED_POLES = 5      # implied closed-loop pole radius beyond health_pole_limit
uint8 health_reason
uint64 fallbacks
# Largest modulus of the closed-loop poles the current estimate implies [-] (roots of
# z^2 + (theta[2] - q0 f0/g0) z + (theta[3] - q0 f1/g0); at the estimator's fixed point these
# are the true GMV closed-loop poles, the roots of B + q0 A, see flutter_core.str_health).
float64 implied_pole_radius

# Mode requests and stores-release events that arrived after their effective sample and were
# applied late (a lockstep run with late events is not reproducible) [count].
uint64 late_events
