# One sample of the combined (synthetic) flutter-mode sensor, published by the plant at the
# sample rate (100 Hz by default). This is the only measurement the self-tuning regulator sees.

# stamp: the sampling instant t (sim time under lockstep); frame_id: "flutter_mode".
std_msgs/Header header

# Sample index t, starting at 0 and increasing by exactly 1 per sample. A gap means lost samples.
uint64 sequence

# Combined modal sensor output y_t [g] (load-factor units, as in the paper's eq. 2.1).
float64 y
