//! cavenav_sensors
