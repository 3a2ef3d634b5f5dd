# Flight condition and ground truth of the plant, published by the plant at a low rate and on
# every change. The STR never subscribes to this; it is for analysis and for the supervisor.

uint8 STORES_CARRIED = 0   # wing carries its stores
uint8 STORES_RELEASED = 1  # stores released: unloaded wing, lower flutter speed

std_msgs/Header header

# Sample index t at which this condition holds (= ModalSensorSample.sequence).
uint64 sample_index

# Airspeed over the (stores-carried) flutter speed, V/Vf [-].
float64 speed_ratio

# Stores configuration (STORES_* above).
uint8 stores

# Plant model the simulation runs: "reduced" (second-order ARMAX) or a full-order model name.
string plant_model

# True discrete coefficients of the second-order model at this condition, sample time dt:
# A(z^-1) = 1 + a[0] z^-1 + a[1] z^-2 [-], B(z^-1) = b[0] + b[1] z^-1 [g/rad],
# C(z^-1) = 1 + c[0] z^-1 + c[1] z^-2 [-]. For a full-order plant: its design-model fit.
float64[2] a
float64[2] b
float64[2] c
# Sample time [s].
float64 dt

# Continuous noise intensities: gust V (white noise of intensity 1 = 6 ft/s rms gust) [-]
# and sensor noise W [g^2 s].
float64 gust_intensity
float64 sensor_noise_intensity
