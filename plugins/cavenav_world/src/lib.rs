//! cavenav_world
