//! cavenav
