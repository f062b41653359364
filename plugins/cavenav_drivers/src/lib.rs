//! cavenav_drivers
