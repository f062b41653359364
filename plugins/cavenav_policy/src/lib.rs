//! cavenav_policy
