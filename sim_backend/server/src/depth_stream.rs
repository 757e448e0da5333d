//! The in-hand camera's stream: a thread that renders scene snapshots and publishes them as
//! `DepthFrame`s, so that the ~9 ms of ray casting never runs on the physics thread.
//!
//! iceoryx2 ports stay on the thread that opened them, so the render thread owns its own node
//! and publisher. Each frame is written straight into a loaned shared-memory sample.

use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::Isometry3;
use orl_drivers::sim_client::protocol::SIM_DEPTH_FRAME;
use orl_messages::{CameraIntrinsics, DepthFrame, Ipc, Pose, TopicPublisher};
use orl_process::scheduling::{BATCH_NICE, set_thread_nice};
use orl_sim_world::depth_camera::{DepthCamera, DepthImage, RenderShape};

use crate::error::ServerError;

/// One frame to render: the scene and camera as they were at one step.
#[derive(Debug, Clone)]
pub struct RenderJob {
    pub shapes: Vec<RenderShape>,
    /// World pose of the optical frame, for the ray casting.
    pub camera_world: Isometry3<f64>,
    /// The same pose in the robot base frame, as the frame carries it.
    pub camera_in_base: Pose,
    pub time_ns: u64,
    pub sequence: u64,
    /// Noise seed of this frame.
    pub seed: u64,
}

/// The render thread and the channel that feeds it.
#[derive(Debug)]
pub struct DepthStream {
    jobs: Option<SyncSender<RenderJob>>,
    thread: Option<JoinHandle<u64>>,
    /// Wait for the thread instead of dropping a frame when it is busy (lock-step runs, where
    /// every frame must come out for the run to be reproducible).
    blocking: bool,
    dropped: u64,
}

/// An idle render thread repeats its newest frame (same sequence) this often: iceoryx2 hands a
/// late subscriber the history only when the publisher next sends, and a lock-step server may
/// not render again for a long time. Half the 100 ms deadline of `orl/sim/depth_frame`.
const FRAME_REPEAT: Duration = Duration::from_millis(50);

/// What a frame carries besides its pixels.
#[derive(Debug, Clone, Copy)]
struct FrameStamp {
    time_ns: u64,
    sequence: u64,
    camera_in_base: Pose,
}

fn publish(
    publisher: &TopicPublisher<DepthFrame>,
    camera: &DepthCamera,
    image: &DepthImage,
    stamp: &FrameStamp,
) -> Result<(), String> {
    let mut sample = publisher.loan().map_err(|e| e.to_string())?;
    let frame = sample.payload_mut();
    frame
        .set_size(image.width, image.height)
        .map_err(|e| e.to_string())?;
    frame.pixels_mut().copy_from_slice(&image.data);
    frame.time_ns = stamp.time_ns;
    frame.sequence = stamp.sequence;
    let k = &camera.intrinsics;
    frame.intrinsics = CameraIntrinsics {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
    };
    frame.depth_unit_m = image.depth_unit;
    frame.camera_pose = stamp.camera_in_base;
    publisher.send(sample).map_err(|e| e.to_string())?;
    Ok(())
}

fn render_loop(
    publisher: TopicPublisher<DepthFrame>,
    camera: DepthCamera,
    jobs: Receiver<RenderJob>,
    pool: rayon::ThreadPool,
) -> u64 {
    let mut image = DepthImage::default();
    let mut published = 0;
    let mut last: Option<FrameStamp> = None;
    loop {
        let stamp = match jobs.recv_timeout(FRAME_REPEAT) {
            Ok(job) => {
                pool.install(|| {
                    camera.render_into(&job.shapes, &job.camera_world, job.seed, &mut image)
                });
                let stamp = FrameStamp {
                    time_ns: job.time_ns,
                    sequence: job.sequence,
                    camera_in_base: job.camera_in_base,
                };
                published += 1;
                last = Some(stamp);
                stamp
            }
            Err(RecvTimeoutError::Timeout) => match last {
                Some(stamp) => stamp,
                None => continue,
            },
            Err(RecvTimeoutError::Disconnected) => return published,
        };
        if let Err(e) = publish(&publisher, &camera, &image, &stamp) {
            tracing::warn!("depth frame {} not published: {e}", stamp.sequence);
        }
    }
}

/// Puts the calling render thread at batch weight ([`BATCH_NICE`]) when `batch`.
fn lower_priority(batch: bool) {
    if !batch {
        return;
    }
    if let Err(e) = set_thread_nice(BATCH_NICE) {
        tracing::warn!("render thread left at normal priority: {e}");
    }
}

impl DepthStream {
    /// Starts the render thread with its own node in `namespace` and a pool of
    /// `render_threads` ray casters, all at batch weight when `batch_weight` (beside a
    /// physics thread without SCHED_FIFO; beside one with it the renderer, the simulated
    /// camera's own hardware, keeps a normal weight so other programs cannot starve it);
    /// returns once its publisher is open (or failed to open).
    pub fn spawn(
        namespace: &str,
        camera: DepthCamera,
        blocking: bool,
        render_threads: usize,
        batch_weight: bool,
    ) -> Result<Self, ServerError> {
        // A pool of its own, smaller than the machine: rendering on every core would compete
        // with the 1 kHz physics thread for each of them.
        // Its threads run at batch weight where the physics thread cannot preempt them by
        // SCHED_FIFO: a frame may come late, a physics tick may not.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(render_threads.max(1))
            .thread_name(|i| format!("orl-sim-ray-{i}"))
            .start_handler(move |_| lower_priority(batch_weight))
            .build()
            .map_err(|e| ServerError::DepthStream(format!("render pool: {e}")))?;
        let (jobs_tx, jobs_rx) = sync_channel::<RenderJob>(1);
        let (ready_tx, ready_rx) = sync_channel::<Result<(), String>>(1);
        let namespace = namespace.to_owned();
        let thread = std::thread::Builder::new()
            .name("orl-sim-depth".into())
            .spawn(move || {
                lower_priority(batch_weight);
                let opened = Ipc::builder("orl-sim-camera")
                    .namespace(&namespace)
                    .open()
                    .and_then(|ipc| ipc.publisher(&SIM_DEPTH_FRAME).map(|p| (ipc, p)));
                match opened {
                    Ok((_ipc, publisher)) => {
                        let _ = ready_tx.send(Ok(()));
                        render_loop(publisher, camera, jobs_rx, pool)
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        0
                    }
                }
            })
            .map_err(|e| ServerError::DepthStream(format!("spawning: {e}")))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                jobs: Some(jobs_tx),
                thread: Some(thread),
                blocking,
                dropped: 0,
            }),
            Ok(Err(e)) => Err(ServerError::DepthStream(e)),
            Err(_) => Err(ServerError::DepthStream(
                "the thread ended before opening its publisher".into(),
            )),
        }
    }

    /// Hands a frame to the thread; in real time a busy thread means the frame is dropped.
    pub fn submit(&mut self, job: RenderJob) -> Result<(), ServerError> {
        let jobs = self
            .jobs
            .as_ref()
            .ok_or_else(|| ServerError::DepthStream("already finished".into()))?;
        let gone = || ServerError::DepthStream("the render thread ended".into());
        if self.blocking {
            return jobs.send(job).map_err(|_| gone());
        }
        match jobs.try_send(job) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => {
                self.dropped += 1;
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => Err(gone()),
        }
    }

    /// Frames dropped because the thread was still rendering the previous one.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Renders what is queued, stops the thread and returns how many frames it published.
    pub fn finish(&mut self) -> u64 {
        self.jobs = None;
        self.thread.take().and_then(|t| t.join().ok()).unwrap_or(0)
    }
}

impl Drop for DepthStream {
    fn drop(&mut self) {
        self.finish();
    }
}
