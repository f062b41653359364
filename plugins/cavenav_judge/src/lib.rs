//! cavenav_judge
