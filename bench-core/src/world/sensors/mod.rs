//! The paper's sensor rig, rendered from a [`crate::world::scene::Scene`] and a vehicle frame:
//! the RGB camera (CPU rasteriser + ray-cast ground), the 32-channel LiDAR, and the
//! ground texture they share. Encoding into the contract's arrays is [`crate::contract::encode`]'s job.

mod camera;
mod lidar;
mod raster;

pub use camera::{CAMERA_FOV_DEG, CAMERA_MOUNT_M, Camera, Lighting};
pub use lidar::{
    LIDAR_CHANNELS, LIDAR_LOWER_DEG, LIDAR_MOUNT_M, LIDAR_POINTS, LIDAR_RANGE_M, LIDAR_UPPER_DEG,
    Lidar,
};
pub use raster::{NEAR_M, Needed, Target};
