//! Faults injected into the published frame stream, for hardware-in-the-loop regression suites
//! (`orl hil`): frames dropped, delayed, or noised in bursts, after capture and before
//! publication, so the same faults hit the simulated camera and the RealSense alike.
//!
//! Nothing here reads a clock: every time is passed in (capture stamps, or the caller's
//! CLOCK_MONOTONIC), so the tests drive it with a fake one. Each fault draws from its own
//! ChaCha stream of `--fault-seed`, so adding one fault leaves the draws of the others as they
//! were.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::str::FromStr;
use std::time::Duration;

use orl_messages::depth::FrameSizeError;
use orl_messages::{DepthFrame, boxed_default};
use rand::SeedableRng;
use rand::distr::{Bernoulli, Distribution};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Longest `--delay-frames-ms`: the queue holds every frame of the delay (0.8 MB each), and a
/// frame this late is far past any consumer's deadline already.
pub const MAX_DELAY: Duration = Duration::from_millis(2000);

/// Frames beyond `fps x delay` the delay queue holds, for capture jitter.
const QUEUE_SPARE: usize = 2;

/// ChaCha streams of the random faults (one seed, independent draws).
const DROP_STREAM: u64 = 1;
const NOISE_STREAM: u64 = 2;

/// `--depth-noise-bursts SIGMA_M,EVERY_S,FOR_S`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseBursts {
    /// Standard deviation of the added depth, m.
    pub sigma_m: f64,
    /// A burst starts every `every`, the first `every` after the first frame.
    pub every: Duration,
    /// Each burst lasts this long (at most `every`).
    pub length: Duration,
}

impl NoiseBursts {
    /// Whether a frame captured `since_first` after the first frame is in a burst: bursts are
    /// `[k every, k every + length)` for k = 1, 2, ..., so a run starts with clean frames.
    pub fn active(&self, since_first: Duration) -> bool {
        let (t, every) = (since_first.as_nanos(), self.every.as_nanos());
        t >= every && t % every < self.length.as_nanos()
    }
}

impl FromStr for NoiseBursts {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        let [sigma, every, length] = parts[..] else {
            return Err(format!(
                "{text:?}: expected SIGMA_M,EVERY_S,FOR_S (three numbers)"
            ));
        };
        let positive = |v: &str, what: &str| -> Result<f64, String> {
            match v.parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
                Ok(x) => Err(format!("{what} {x} must be a positive number")),
                Err(_) => Err(format!("{what} {v:?} is not a number")),
            }
        };
        let sigma_m = positive(sigma, "SIGMA_M")?;
        let (every_s, for_s) = (positive(every, "EVERY_S")?, positive(length, "FOR_S")?);
        let bursts = NoiseBursts {
            sigma_m,
            every: Duration::try_from_secs_f64(every_s).map_err(|e| format!("EVERY_S: {e}"))?,
            length: Duration::try_from_secs_f64(for_s).map_err(|e| format!("FOR_S: {e}"))?,
        };
        bursts.check().map(|()| bursts)
    }
}

impl NoiseBursts {
    fn check(&self) -> Result<(), String> {
        if !(self.sigma_m.is_finite() && self.sigma_m > 0.0) {
            return Err(format!(
                "SIGMA_M {} must be a positive number",
                self.sigma_m
            ));
        }
        if self.every.is_zero() || self.length.is_zero() {
            return Err("EVERY_S and FOR_S must be above 0".into());
        }
        if self.length > self.every {
            return Err(format!(
                "a burst of FOR_S {} s does not fit in its period EVERY_S {} s",
                self.length.as_secs_f64(),
                self.every.as_secs_f64()
            ));
        }
        Ok(())
    }
}

/// A bad fault setting, naming its option.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    #[error("--drop-frames {0}: {1}")]
    Drop(f64, &'static str),
    #[error("--delay-frames-ms {0}: must be 1 to {max}", max = MAX_DELAY.as_millis())]
    Delay(u128),
    #[error("--depth-noise-bursts: {0}")]
    Noise(String),
}

const DROP_RANGE: &str = "must be in [0, 1)";

/// The faults of a run; the default injects none.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultConfig {
    /// Chance that a frame that would be published is dropped; 0 drops none.
    pub drop_probability: f64,
    /// Each frame is published this long after it would have been.
    pub delay: Option<Duration>,
    pub noise: Option<NoiseBursts>,
    /// Seed of the drop and noise draws.
    pub seed: u64,
}

impl FaultConfig {
    pub fn is_active(&self) -> bool {
        self.drop_probability != 0.0 || self.delay.is_some() || self.noise.is_some()
    }

    /// The same checks as the command line's parsers, for configurations built in code.
    pub fn check(&self) -> Result<(), FaultError> {
        if !(0.0..1.0).contains(&self.drop_probability) {
            return Err(FaultError::Drop(self.drop_probability, DROP_RANGE));
        }
        if let Some(d) = self.delay
            && (d < Duration::from_millis(1) || d > MAX_DELAY)
        {
            return Err(FaultError::Delay(d.as_millis()));
        }
        if let Some(n) = &self.noise {
            n.check().map_err(FaultError::Noise)?;
        }
        Ok(())
    }

    /// One line naming the active faults, for the log at start; `max_rate_hz` sizes the delay
    /// queue as [`DelayQueue::for_rate`] does.
    pub fn describe(&self, max_rate_hz: f64) -> String {
        let mut parts = Vec::new();
        if self.drop_probability != 0.0 {
            parts.push(format!(
                "each frame dropped with probability {}",
                self.drop_probability
            ));
        }
        if let Some(d) = self.delay {
            let frames = delay_queue_capacity(d, max_rate_hz);
            parts.push(format!(
                "frames published {} ms late (queue of at most {frames} frames, {:.1} MB)",
                d.as_millis(),
                ((frames + 1) * size_of::<DepthFrame>()) as f64 / 1e6
            ));
        }
        if let Some(n) = &self.noise {
            parts.push(format!(
                "depth noise of {} m on valid pixels for {} s every {} s",
                n.sigma_m,
                n.length.as_secs_f64(),
                n.every.as_secs_f64()
            ));
        }
        let mut line = parts.join("; ");
        if self.drop_probability != 0.0 || self.noise.is_some() {
            let _ = write!(line, " (--fault-seed {})", self.seed);
        }
        line
    }
}

/// clap value parser of `--drop-frames`.
pub fn parse_drop_probability(text: &str) -> Result<f64, String> {
    let p: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if (0.0..1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("{p} {DROP_RANGE}"))
    }
}

/// clap value parser of `--delay-frames-ms`.
pub fn parse_delay_ms(text: &str) -> Result<Duration, String> {
    let max = MAX_DELAY.as_millis() as u64;
    match text.parse::<u64>() {
        Ok(ms) if (1..=max).contains(&ms) => Ok(Duration::from_millis(ms)),
        _ => Err(format!("{text:?} must be a whole number of ms, 1 to {max}")),
    }
}

/// clap value parser of `--depth-noise-bursts`.
pub fn parse_noise_bursts(text: &str) -> Result<NoiseBursts, String> {
    text.parse()
}

/// What the injector did to a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Injected {
    Untouched,
    Dropped,
    Noised,
}

/// The random faults: drops and noise bursts, decided frame by frame.
#[derive(Debug)]
pub struct FaultInjector {
    drop: Option<(Bernoulli, ChaCha8Rng)>,
    noise: Option<(NoiseBursts, ChaCha8Rng)>,
    /// Capture stamp of the first frame seen: the bursts' time origin. Capture stamps rather
    /// than the wall clock, so bursts fall on the same frames in lock-step too.
    first_ns: Option<u64>,
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

impl FaultInjector {
    /// `config` must have passed [`FaultConfig::check`].
    pub fn new(config: &FaultConfig) -> Self {
        let drop = Bernoulli::new(config.drop_probability)
            .ok()
            .filter(|_| config.drop_probability > 0.0)
            .map(|p| (p, stream(config.seed, DROP_STREAM)));
        Self {
            drop,
            noise: config.noise.map(|n| (n, stream(config.seed, NOISE_STREAM))),
            first_ns: None,
        }
    }

    /// Decides a frame that would be published: dropped, or noised when it was captured in a
    /// burst, or left alone. One drop draw per frame, whatever the other faults do.
    pub fn apply(&mut self, frame: &mut DepthFrame) -> Injected {
        let first = *self.first_ns.get_or_insert(frame.time_ns);
        if let Some((p, rng)) = &mut self.drop
            && p.sample(rng)
        {
            return Injected::Dropped;
        }
        if let Some((bursts, rng)) = &mut self.noise {
            let since = Duration::from_nanos(frame.time_ns.saturating_sub(first));
            if bursts.active(since) && add_depth_noise(frame, bursts.sigma_m, rng) {
                return Injected::Noised;
            }
        }
        Injected::Untouched
    }
}

/// Adds zero-mean Gaussian noise of `sigma_m` to every valid (non-zero) pixel, rounded to the
/// frame's depth unit and kept within 1..=u16::MAX so a valid pixel stays valid; false (and
/// nothing changed) when the frame's depth unit is unusable.
pub fn add_depth_noise(frame: &mut DepthFrame, sigma_m: f64, rng: &mut ChaCha8Rng) -> bool {
    let unit = frame.depth_unit_m;
    if !(unit.is_finite() && unit > 0.0) {
        return false;
    }
    let sigma = sigma_m / unit;
    for d in frame.pixels_mut().iter_mut().filter(|d| **d != 0) {
        let n: f64 = StandardNormal.sample(rng);
        *d = (f64::from(*d) + n * sigma)
            .round()
            .clamp(1.0, f64::from(u16::MAX)) as u16;
    }
    true
}

/// Frames the delay queue holds: every frame the rate gate lets through in `delay`, and a few.
pub fn delay_queue_capacity(delay: Duration, max_rate_hz: f64) -> usize {
    (delay.as_secs_f64() * max_rate_hz).ceil() as usize + QUEUE_SPARE
}

/// Frames waiting out `--delay-frames-ms`, oldest first, in frames allocated once at start:
/// the capture loop writes each frame into [`Self::capture_slot`], queues it, and publishes
/// what [`Self::pop_due`] hands back, so nothing is allocated while it runs.
pub struct DelayQueue {
    delay_ns: u64,
    capacity: usize,
    capture: Box<DepthFrame>,
    /// (due time, frame), due times in order.
    pending: VecDeque<(u64, Box<DepthFrame>)>,
    free: Vec<Box<DepthFrame>>,
}

impl DelayQueue {
    /// A queue of at most `capacity` frames, all allocated here.
    pub fn new(delay: Duration, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            delay_ns: delay.as_nanos() as u64,
            capacity,
            capture: boxed_default(),
            pending: VecDeque::with_capacity(capacity),
            free: (0..capacity).map(|_| boxed_default()).collect(),
        }
    }

    /// A queue sized by [`delay_queue_capacity`].
    pub fn for_rate(delay: Duration, max_rate_hz: f64) -> Self {
        Self::new(delay, delay_queue_capacity(delay, max_rate_hz))
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn len(&self) -> usize {
        self.pending.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// Where the next frame is captured.
    pub fn capture_slot(&mut self) -> &mut DepthFrame {
        &mut self.capture
    }

    /// Queues the frame in the capture slot, due `delay` after `now_ns`; false when the queue
    /// is full (the frame is discarded and its slot captures the next one).
    pub fn push(&mut self, now_ns: u64) -> bool {
        if self.pending.len() >= self.capacity {
            return false;
        }
        // Only when a frame handed out was never given back does this allocate.
        let next = self.free.pop().unwrap_or_else(boxed_default);
        let frame = std::mem::replace(&mut self.capture, next);
        self.pending
            .push_back((now_ns.saturating_add(self.delay_ns), frame));
        true
    }

    /// The oldest frame, if it is due at `now_ns`; give it back with [`Self::recycle`].
    pub fn pop_due(&mut self, now_ns: u64) -> Option<Box<DepthFrame>> {
        if self.pending.front().is_some_and(|(due, _)| *due <= now_ns) {
            self.pending.pop_front().map(|(_, f)| f)
        } else {
            None
        }
    }

    /// Returns a published frame's storage to the queue.
    pub fn recycle(&mut self, frame: Box<DepthFrame>) {
        self.free.push(frame);
    }
}

/// Copies `src` into `dst` field by field (a `DepthFrame` is never built on the stack).
pub fn copy_frame(dst: &mut DepthFrame, src: &DepthFrame) -> Result<(), FrameSizeError> {
    dst.set_size(src.width(), src.height())?;
    dst.pixels_mut().copy_from_slice(src.pixels());
    dst.time_ns = src.time_ns;
    dst.sequence = src.sequence;
    dst.intrinsics = src.intrinsics;
    dst.depth_unit_m = src.depth_unit_m;
    dst.camera_pose = src.camera_pose;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_messages::Pose;

    const MS: u64 = 1_000_000;

    fn small_frame(width: u32, height: u32) -> Box<DepthFrame> {
        let mut f = boxed_default::<DepthFrame>();
        f.set_size(width, height).unwrap();
        f.depth_unit_m = 0.001;
        f
    }

    #[test]
    fn drop_rate_is_near_p_and_the_same_for_a_seed() {
        let run = |p: f64, seed: u64| -> Vec<bool> {
            let mut inj = FaultInjector::new(&FaultConfig {
                drop_probability: p,
                seed,
                ..Default::default()
            });
            let mut f = small_frame(1, 1);
            (0..20_000)
                .map(|i| {
                    f.time_ns = i * 33 * MS;
                    inj.apply(&mut f) == Injected::Dropped
                })
                .collect()
        };
        for p in [0.05, 0.5, 0.9] {
            let drops = run(p, 7);
            let rate = drops.iter().filter(|&&d| d).count() as f64 / drops.len() as f64;
            // Five standard deviations of a binomial rate over 20,000 frames.
            let bound = 5.0 * (p * (1.0 - p) / drops.len() as f64).sqrt();
            assert!(
                (rate - p).abs() < bound,
                "p {p}: rate {rate}, bound {bound}"
            );
            assert_eq!(drops, run(p, 7), "seeded draws repeat");
            assert_ne!(drops, run(p, 8), "another seed draws otherwise");
        }
        assert!(!run(0.0, 7).contains(&true));
    }

    #[test]
    fn drops_do_not_change_with_noise_added() {
        let drops = |noise: Option<NoiseBursts>| -> Vec<bool> {
            let mut inj = FaultInjector::new(&FaultConfig {
                drop_probability: 0.3,
                noise,
                seed: 3,
                ..Default::default()
            });
            let mut f = small_frame(8, 8);
            f.pixels_mut().fill(1000);
            (0..500)
                .map(|i| {
                    f.time_ns = i * 33 * MS;
                    inj.apply(&mut f) == Injected::Dropped
                })
                .collect()
        };
        let noise = NoiseBursts {
            sigma_m: 0.01,
            every: Duration::from_secs(1),
            length: Duration::from_millis(500),
        };
        assert_eq!(drops(None), drops(Some(noise)));
    }

    #[test]
    fn delayed_frames_come_out_in_order_once_due() {
        let mut q = DelayQueue::new(Duration::from_millis(100), 4);
        let t0 = 5_000 * MS;
        for i in 0..3u64 {
            let slot = q.capture_slot();
            slot.set_size(2, 1).unwrap();
            slot.sequence = i;
            slot.time_ns = t0 + i * 33 * MS;
            slot.pixels_mut().fill(i as u16 + 1);
            assert!(q.push(t0 + i * 33 * MS));
        }
        assert_eq!(q.len(), 3);
        assert!(q.pop_due(t0 + 99 * MS).is_none(), "not due before 100 ms");
        let first = q.pop_due(t0 + 100 * MS).expect("due at 100 ms");
        assert_eq!(
            (first.sequence, first.time_ns, first.pixels()),
            (0, t0, &[1, 1][..])
        );
        q.recycle(first);
        assert!(q.pop_due(t0 + 132 * MS).is_none());
        let later: Vec<u64> = std::iter::from_fn(|| q.pop_due(t0 + 500 * MS))
            .map(|f| f.sequence)
            .collect();
        assert_eq!(later, [1, 2]);
        assert!(q.is_empty());
    }

    #[test]
    fn a_full_delay_queue_discards_the_new_frame_and_allocates_nothing() {
        let mut q = DelayQueue::new(Duration::from_millis(50), 2);
        let slots: Vec<*const DepthFrame> = {
            let mut v: Vec<*const DepthFrame> = q.free.iter().map(|b| &**b as *const _).collect();
            v.push(&*q.capture);
            v
        };
        for i in 0..3u64 {
            q.capture_slot().sequence = i;
            assert_eq!(q.push(i * MS), i < 2, "frame {i}");
        }
        assert_eq!(q.len(), 2);
        let mut out = Vec::new();
        for now in [40 * MS, 50 * MS, 51 * MS, 52 * MS] {
            while let Some(f) = q.pop_due(now) {
                out.push((now, f.sequence));
                q.recycle(f);
            }
        }
        assert_eq!(out, [(50 * MS, 0), (51 * MS, 1)]);
        // The same three frames went round: none was allocated on the way.
        let mut now: Vec<*const DepthFrame> = q.free.iter().map(|b| &**b as *const _).collect();
        now.push(&*q.capture);
        let (mut a, mut b) = (slots, now);
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }

    #[test]
    fn queue_capacity_covers_the_delay_at_the_gated_rate() {
        assert_eq!(
            delay_queue_capacity(Duration::from_millis(200), 30.0 / 0.9),
            9
        );
        assert_eq!(delay_queue_capacity(Duration::from_millis(1), 30.0), 3);
    }

    #[test]
    fn copy_frame_copies_every_field() {
        let mut src = small_frame(3, 2);
        src.pixels_mut().copy_from_slice(&[1, 2, 3, 4, 5, 6]);
        src.time_ns = 42;
        src.sequence = 7;
        src.intrinsics.fx = 300.0;
        src.camera_pose = Pose {
            position: [0.1, 0.2, 0.3],
            ..Pose::IDENTITY
        };
        let mut dst = boxed_default::<DepthFrame>();
        copy_frame(&mut dst, &src).unwrap();
        assert_eq!(*dst, *src);
    }

    fn noise_config(sigma_m: f64) -> FaultConfig {
        FaultConfig {
            noise: Some(NoiseBursts {
                sigma_m,
                every: Duration::from_secs(10),
                length: Duration::from_secs(2),
            }),
            seed: 11,
            ..Default::default()
        }
    }

    #[test]
    fn noise_comes_in_bursts_only() {
        let mut inj = FaultInjector::new(&noise_config(0.01));
        let mut f = small_frame(16, 16);
        let s = 1_000 * MS;
        let t0 = 77 * s;
        // (seconds after the first frame, in a burst): [10, 12), [20, 22), ...
        for (t, want) in [
            (0.0, false),
            (5.0, false),
            (9.999, false),
            (10.0, true),
            (11.9, true),
            (12.0, false),
            (19.0, false),
            (21.0, true),
            (22.5, false),
        ] {
            f.pixels_mut().fill(1000);
            f.time_ns = t0 + (t * 1e9) as u64;
            let got = inj.apply(&mut f);
            let changed = f.pixels().iter().any(|&d| d != 1000);
            assert_eq!(got == Injected::Noised, want, "t {t} s");
            assert_eq!(changed, want, "t {t} s: pixels changed");
        }
    }

    #[test]
    fn noise_has_sigma_and_spares_invalid_pixels() {
        let sigma_m = 0.01;
        let mut inj = FaultInjector::new(&noise_config(sigma_m));
        let mut f = small_frame(848, 480);
        // Every third pixel saw nothing; the rest at 1.5 m, and a few at the ends of the range.
        for (i, d) in f.pixels_mut().iter_mut().enumerate() {
            *d = if i % 3 == 0 { 0 } else { 1500 };
        }
        f.pixels_mut()[1] = 1;
        f.pixels_mut()[2] = u16::MAX;
        f.time_ns = 0;
        assert_eq!(
            inj.apply(&mut f),
            Injected::Untouched,
            "first frame: no burst"
        );
        let before = f.pixels().to_vec();
        f.time_ns = 10_500 * MS;
        assert_eq!(inj.apply(&mut f), Injected::Noised);
        let mut added = Vec::new();
        for (i, (&b, &a)) in before.iter().zip(f.pixels()).enumerate() {
            if b == 0 {
                assert_eq!(a, 0, "pixel {i}: invalid stays invalid");
            } else {
                assert_ne!(a, 0, "pixel {i}: valid stays valid");
                if i > 2 {
                    added.push((f64::from(a) - f64::from(b)) * f.depth_unit_m);
                }
            }
        }
        let n = added.len() as f64;
        let mean = added.iter().sum::<f64>() / n;
        let std = (added.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        // 271,000 draws: the mean within 5 sigma / sqrt(n), the std within 1% (rounding to
        // 1 mm adds 1/12 mm^2 of variance, 0.04%).
        assert!(mean.abs() < 5.0 * sigma_m / n.sqrt(), "mean {mean}");
        assert!((std / sigma_m - 1.0).abs() < 0.01, "std {std}");
    }

    #[test]
    fn noise_needs_a_usable_depth_unit() {
        let mut rng = stream(0, NOISE_STREAM);
        let mut f = small_frame(4, 1);
        f.pixels_mut().fill(100);
        f.depth_unit_m = 0.0;
        assert!(!add_depth_noise(&mut f, 0.01, &mut rng));
        assert!(f.pixels().iter().all(|&d| d == 100));
    }

    #[test]
    fn option_values_are_checked() {
        assert_eq!(parse_drop_probability("0"), Ok(0.0));
        assert_eq!(parse_drop_probability("0.25"), Ok(0.25));
        for bad in ["1", "1.5", "-0.1", "NaN", "half"] {
            assert!(parse_drop_probability(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_delay_ms("150"), Ok(Duration::from_millis(150)));
        for bad in ["0", "-5", "2001", "1.5", ""] {
            assert!(parse_delay_ms(bad).is_err(), "{bad}");
        }
        assert_eq!(
            parse_noise_bursts("0.005, 10, 2"),
            Ok(NoiseBursts {
                sigma_m: 0.005,
                every: Duration::from_secs(10),
                length: Duration::from_secs(2),
            })
        );
        for bad in [
            "0.01,10",
            "0.01,10,2,1",
            "0,10,2",
            "0.01,0,0",
            "0.01,1,2",
            "a,1,1",
            "inf,1,1",
        ] {
            assert!(parse_noise_bursts(bad).is_err(), "{bad}");
        }
        let config = FaultConfig {
            drop_probability: 1.0,
            ..Default::default()
        };
        assert_eq!(
            config.check().unwrap_err().to_string(),
            "--drop-frames 1: must be in [0, 1)"
        );
        let config = FaultConfig {
            delay: Some(Duration::from_secs(3)),
            ..Default::default()
        };
        assert!(
            config
                .check()
                .unwrap_err()
                .to_string()
                .starts_with("--delay-frames-ms 3000")
        );
        assert!(!FaultConfig::default().is_active());
        assert!(FaultConfig::default().check().is_ok());
    }

    #[test]
    fn the_start_line_names_each_fault() {
        let config = FaultConfig {
            drop_probability: 0.5,
            delay: Some(Duration::from_millis(200)),
            ..noise_config(0.01)
        };
        let line = config.describe(30.0 / 0.9);
        assert!(line.contains("probability 0.5"), "{line}");
        assert!(
            line.contains("200 ms late (queue of at most 9 frames"),
            "{line}"
        );
        assert!(
            line.contains("0.01 m on valid pixels for 2 s every 10 s"),
            "{line}"
        );
        assert!(line.ends_with("(--fault-seed 11)"), "{line}");
    }
}
