//! cavenav_physics
