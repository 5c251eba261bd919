# Kalibr's IMU noise model (continuous time) of a consumer MEMS IMU (BMI085-class, as
# allan_variance_ros measures one): the recordings' --imu-noise
update_rate: 500.0
accelerometer_noise_density: 2.0e-3   # [m/s^2/sqrt(Hz)]
accelerometer_random_walk: 3.0e-4     # [m/s^3/sqrt(Hz)]
gyroscope_noise_density: 1.7e-4       # [rad/s/sqrt(Hz)]
gyroscope_random_walk: 2.0e-5         # [rad/s^2/sqrt(Hz)]
