//! The batched API without ECS: frames, batches split over several dispatches, and the errors
//! that name what is wrong.

mod common;

use cavenav_core::{Camera, CameraSettings, CaveMap, Lidar, Preset};
use cavenav_gpu::{png_bytes, AgentPose, GpuError, GpuOptions, GpuSensors, Readback, Want};
use cavenav_sensors::{CameraRenderer, LidarScanner};
use common::{gpu_or_skip, pillar_map, Poses};

fn paper_tables() -> (LidarScanner, CameraRenderer) {
    let p = Preset::paper();
    (LidarScanner::new(&p.lidar).unwrap(), CameraRenderer::new(&p.camera).unwrap())
}

fn agents(map: &CaveMap, n: usize, seed: u64) -> Vec<AgentPose> {
    let mut poses = Poses::new(seed);
    (0..n).map(|_| AgentPose { map: 0, pose: poses.pose(map) }).collect()
}

fn cast(gpu: &mut GpuSensors, map: &CaveMap, agents: &[AgentPose]) -> (Vec<Lidar>, Vec<Camera>) {
    let mut l = vec![Lidar::default(); agents.len()];
    let mut c = vec![Camera::default(); agents.len()];
    gpu.cast(&[map], agents, &mut l, &mut c).unwrap();
    (l, c)
}

#[test]
fn frames_through_the_texture_match_the_cast() {
    let Some(mut gpu) = gpu_or_skip("frames_through_the_texture_match_the_cast") else { return };
    let (l, c) = paper_tables();
    gpu.configure(Some(&l), Some(&c)).unwrap();
    let map = pillar_map();
    let batch = agents(&map, 300, 1);
    let (_, cameras) = cast(&mut gpu, &map, &batch);
    let frames = gpu.frames(&batch).unwrap();
    assert_eq!(frames.len(), batch.len());
    for (i, (frame, camera)) in frames.iter().zip(&cameras).enumerate() {
        assert_eq!((frame.width(), frame.height()), (64, 64));
        assert_eq!(frame.as_raw(), &camera.pixels, "agent {i}");
    }
    // Through several dispatches too (each atlas holds one dispatch's images).
    let mut split =
        GpuSensors::with_options(&GpuOptions { max_agents_per_pass: Some(9), ..Default::default() }).unwrap();
    split.configure(Some(&l), Some(&c)).unwrap();
    split.upload_map(0, &map).unwrap();
    assert_eq!(split.frames(&batch[..40]).unwrap(), frames[..40]);
    let png = png_bytes(&frames[0]).unwrap();
    assert_eq!(image::load_from_memory(&png).unwrap().to_rgb8(), frames[0]);
}

#[test]
fn a_batch_split_over_several_dispatches_gives_the_same_readings() {
    let Some(mut whole) = gpu_or_skip("a_batch_split_over_several_dispatches_gives_the_same_readings") else { return };
    let options = GpuOptions { max_agents_per_pass: Some(7), ..Default::default() };
    let mut split = GpuSensors::with_options(&options).unwrap();
    let (l, c) = paper_tables();
    whole.configure(Some(&l), Some(&c)).unwrap();
    split.configure(Some(&l), Some(&c)).unwrap();
    let map = pillar_map();
    let batch = agents(&map, 100, 2);
    assert_eq!(cast(&mut whole, &map, &batch), cast(&mut split, &map, &batch));
    let mut passes = 0;
    let timings = split.cast_each(&batch, Want::BOTH, |_, _| passes += 1).unwrap();
    assert_eq!((timings.passes, timings.agents, passes), (15, 100, 100));
    // Casting again gives the same bits (nothing is left over from the last batch).
    assert_eq!(cast(&mut split, &map, &batch), cast(&mut split, &map, &batch));
}

#[test]
fn sensors_may_be_cast_one_at_a_time() {
    let Some(mut gpu) = gpu_or_skip("sensors_may_be_cast_one_at_a_time") else { return };
    let (l, c) = paper_tables();
    gpu.configure(Some(&l), Some(&c)).unwrap();
    let map = pillar_map();
    let batch = agents(&map, 50, 3);
    let (lidars, cameras) = cast(&mut gpu, &map, &batch);
    let mut only_lidar = vec![Lidar::default(); batch.len()];
    gpu.cast(&[&map], &batch, &mut only_lidar, &mut []).unwrap();
    assert_eq!(only_lidar, lidars);
    let mut only_camera = vec![Camera::default(); batch.len()];
    gpu.cast(&[&map], &batch, &mut [], &mut only_camera).unwrap();
    assert_eq!(only_camera, cameras);
    // A LiDAR-only configuration renders no image.
    gpu.configure(Some(&l), None).unwrap();
    let err = gpu.cast(&[&map], &batch, &mut [], &mut only_camera).unwrap_err();
    assert!(err.to_string().contains("camera was asked for but not configured"), "{err}");
}

#[test]
fn bad_requests_are_named() {
    let Some(mut gpu) = gpu_or_skip("bad_requests_are_named") else { return };
    let map = pillar_map();
    let batch = agents(&map, 3, 4);
    let msg = |e: GpuError| e.to_string();
    let err = gpu.cast_each(&batch, Want::BOTH, |_, _| {}).unwrap_err();
    assert!(msg(err).contains("cast before configure"));
    let (l, c) = paper_tables();
    gpu.configure(Some(&l), Some(&c)).unwrap();
    let err = gpu.cast_each(&batch, Want::BOTH, |_, _| {}).unwrap_err();
    assert!(msg(err).contains("map slot 0 which holds no map"));
    let mut two = vec![Lidar::default(); 2];
    let err = gpu.cast(&[&map], &batch, &mut two, &mut []).unwrap_err();
    assert!(msg(err).contains("lidars has 2 entries for 3 agents"));
    let stray = [AgentPose { map: 4, ..batch[0] }];
    let err = gpu.cast(&[&map], &stray, &mut [], &mut []).unwrap_err();
    assert!(msg(err).contains("agent 0 stands on map 4 of 1"));
    let wide = CameraRenderer::new(&CameraSettings { width: 1500, ..Default::default() }).unwrap();
    let err = gpu.configure(None, Some(&wide)).unwrap_err();
    assert!(matches!(err, GpuError::Unsupported { key: "camera.width", .. }), "{err}");
    let err = gpu.configure_settings(&Preset::paper().lidar, &CameraSettings { fov_deg: 200.0, ..Default::default() });
    assert!(msg(err.unwrap_err()).contains("camera.fov_deg"));
    let err = gpu.upload_map(0, &CaveMap::filled(0, 4, cavenav_core::Cell::Free)).unwrap_err();
    assert!(msg(err).contains("no cells"));
    // An empty batch is fine.
    assert_eq!(gpu.cast(&[&map], &[], &mut [], &mut []).unwrap().agents, 0);
}

#[test]
fn only_the_readback_ranges_leave_the_gpu() {
    let Some(mut whole) = gpu_or_skip("only_the_readback_ranges_leave_the_gpu") else { return };
    // Several dispatches, so the ranges cut across passes.
    let mut split =
        GpuSensors::with_options(&GpuOptions { max_agents_per_pass: Some(6), ..Default::default() }).unwrap();
    let (l, c) = paper_tables();
    let map = pillar_map();
    let batch = agents(&map, 40, 6);
    for gpu in [&mut whole, &mut split] {
        gpu.configure(Some(&l), Some(&c)).unwrap();
        gpu.upload_map(0, &map).unwrap();
    }
    let (lidars, cameras) = cast(&mut whole, &map, &batch);
    let readback = Readback { lidar: 5..31, camera: 0..17 };
    for gpu in [&mut whole, &mut split] {
        let mut got = vec![(Lidar::default(), Camera::default()); batch.len()];
        let t = gpu
            .cast_par_readback(&batch, Want::BOTH, &readback, &mut got, |(l, c), r| {
                r.lidar_into(l);
                r.camera_into(c);
            })
            .unwrap();
        assert_eq!(t.readback_bytes, 26 * 20 * 4 + 17 * 64 * 64 * 3, "bytes copied back");
        for (i, (lidar, camera)) in got.iter().enumerate() {
            let want_lidar = if readback.lidar.contains(&i) { lidars[i].clone() } else { Lidar::default() };
            let want_camera = if readback.camera.contains(&i) { cameras[i].clone() } else { Camera::default() };
            assert_eq!((lidar, camera), (&want_lidar, &want_camera), "agent {i}");
        }
    }
    // Nothing read back: the batch is computed, nothing is delivered, ranges past the end are cut.
    let mut got = vec![(Lidar::default(), Camera::default()); batch.len()];
    let t = whole
        .cast_par_readback(&batch, Want::BOTH, &Readback { lidar: 40..99, camera: 0..0 }, &mut got, |(l, c), r| {
            assert!(!r.lidar_into(l) && !r.camera_into(c));
        })
        .unwrap();
    assert_eq!((t.agents, t.readback_bytes), (40, 0));
    assert_eq!(Readback::none(), Readback { lidar: 0..0, camera: 0..0 });
}

#[test]
fn buffers_above_the_device_limit_are_named() {
    if gpu_or_skip("buffers_above_the_device_limit_are_named").is_none() {
        return;
    }
    // 64 KiB per buffer: 5 images per dispatch, and 2048 agents' records (64 KiB) at most.
    let small = GpuOptions { max_buffer_bytes: Some(1 << 16), ..Default::default() };
    let mut gpu = GpuSensors::with_options(&small).unwrap();
    let (l, c) = paper_tables();
    gpu.configure(Some(&l), Some(&c)).unwrap();
    let map = pillar_map();
    let batch = agents(&map, 12, 7);
    let (mut lidars, mut cameras) = (vec![Lidar::default(); 12], vec![Camera::default(); 12]);
    let timings = gpu.cast(&[&map], &batch, &mut lidars, &mut cameras).unwrap();
    assert_eq!(timings.passes, 3, "12 images of 12 KiB in buffers of 64 KiB");
    for (i, a) in batch.iter().enumerate() {
        let mut want = Lidar::default();
        l.scan(&map, &a.pose, &mut want);
        assert_eq!(lidars[i], want, "agent {i}");
    }
    // 8192 agents' records need 256 KiB in one buffer.
    let many = agents(&map, 8192, 8);
    let err = gpu.cast_each(&many, Want::BOTH, |_, _| {}).unwrap_err();
    assert!(err.is_out_of_memory(), "{err}");
    assert_eq!(
        err.to_string(),
        "agents needs a buffer of 262144 bytes but the GPU allows at most 65536 bytes per buffer"
    );
}
