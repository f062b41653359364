#![doc = include_str!("../README.md")]

pub mod authors;
mod camera;
mod error;
pub mod fan;
mod lidar;
mod plugin;
pub mod ray;

pub use camera::{
    background_value, decimal, full_half_height, render_camera, shade, slice_half_height, slice_rows, CameraRenderer,
    MAX_CAMERA_SIDE,
};
pub use cavenav_core::SensorReadback;
pub use error::SensorError;
pub use lidar::{scan_lidar, LidarScanner, MAX_LIDAR_RAYS};
pub use plugin::{
    cast_lidar_rays, prepare_sensor_tables, render_cameras, senses_on_cpu, SensorBackend, SensorConsumers,
    SensorReaders, SensorSystems, SensorTables, SensorsPlugin,
};
pub use ray::{cast_ray, cast_ray_dir, direction_deg, Face, Hit, RayHit};

/// The usual imports for using the sensors.
pub mod prelude {
    pub use crate::{
        cast_ray, render_camera, scan_lidar, CameraRenderer, LidarScanner, SensorBackend, SensorConsumers, SensorError,
        SensorReadback, SensorsPlugin,
    };
}
