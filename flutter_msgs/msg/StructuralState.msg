# Structural state of the full-order plant (the typical section of docs/full-order-model.md)
# at one sensor sample, published by the plant every sample, only with plant_model full_order
# (the reduced model is modal and has no pitch or plunge). Truth for analysis: the STR never
# sees it. Sign conventions are Theodorsen's (NACA Report 496).

# stamp: the sampling instant t, the same as the ModalSensorSample of this sample;
# frame_id: "typical_section".
std_msgs/Header header

# Sample index t of the ModalSensorSample measured in this state (one message per sample).
uint64 sample_index

# Pitch angle theta [rad], positive nose up.
float64 pitch_angle

# Pitch rate dtheta/dt [rad/s], positive nose up.
float64 pitch_rate

# Plunge h [m] of the elastic axis, positive down.
float64 plunge

# Plunge rate dh/dt [m/s], positive down.
float64 plunge_rate

# Flap (aileron) deflection beta after the first-order actuator [rad], positive trailing edge
# down: what the command u became, lagged by the actuator (not limited by it).
float64 flap_deflection

# Vertical gust velocity w_g acting over this sample [m/s], positive up.
float64 gust_velocity
