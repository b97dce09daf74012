//! Multi-view fusion: every camera's tracks of one site become one set of objects, each with one
//! global identity, one position and its uncertainty.
//!
//! The paper's rules are the starting point: a new camera track joins the nearest existing object
//! within a gate or starts a new one; several cameras' views are combined; when every camera loses an
//! object it is predicted from its recent motion. Here:
//! - each object has a 3D constant-velocity filter ([`filter`]) updated with every camera's
//!   back-projected position and *its* covariance, so a grazing or degraded view counts for little;
//! - each camera frame is one association step ([`associate`]): its observations against all objects
//!   by Mahalanobis distance, one-to-one within the camera, solved globally; the frames synchronised
//!   cameras took at one instant are associated together, each camera against the objects as the
//!   others place them ([`instant`]);
//! - a camera track is bound to an object by evidence over several frames ([`binding`]), and the
//!   binding makes that pairing cheaper next time: identities hold when people meet and part;
//! - when other cameras saw the object within the synchronisation window, the rays are intersected
//!   ([`triangulate`]) and combined with the map hit (covariance intersection, since they share pixels);
//! - duplicates (one person started twice from two cameras) merge once they have stayed together and
//!   were never seen apart by one camera ([`merge`]);
//! - objects that leave every view coast on their filter (velocity decaying), are reported as
//!   `predicted`, and an object re-entering within `max_lost` seconds gets its id back when position,
//!   time and appearance agree.
//!
//! Offline runs can also have every confirmed object's state recorded after each frame
//! ([`Fusion::record_states`]) for a smoother that uses later frames too ([`smoother`]).
//!
//! Frames must come in time order (see [`sync`] for a bounded re-ordering buffer); a frame older
//! than an object's state is fused without prediction.

pub mod associate;
pub mod binding;
pub mod filter;
pub mod instant;
pub mod merge;
pub mod object;
pub mod smoother;
pub mod sync;
pub mod triangulate;

use std::collections::HashMap;

use nalgebra::{Matrix3, Point3, Vector3};

use crate::backproject::GroundPoint;
use crate::error::{Result, TrackingError};
use crate::io::objects::method;
use binding::Binding;
use filter::Process;
use object::{Family, Object};
use smoother::FilterRecord;
use triangulate::WeightedRay;

/// Fusion parameters. `Default` gives the values below; [`FusionConfig::from_toml_over`] changes
/// any subset of them from a TOML file.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusionConfig {
    /// Horizontal white-acceleration density for people, m²/s³. Default 0.3 (walkers keep their pace;
    /// 1.0 followed the pixel noise: WILDTRACK IDF1 0.82 against 0.85, synthetic ATE 0.31 against 0.29).
    pub person_accel: f64,
    /// For machines. Default 0.3.
    pub machine_accel: f64,
    /// Vertical (terrain following) density. Default 0.1.
    pub vertical_accel: f64,
    /// Velocity prior std of a new object, m/s. Default 1.5.
    pub speed_std: f64,
    /// An object not updated for this long coasts with decaying velocity, s. Default 0.5.
    pub coast_after: f64,
    /// Velocity decay time constant while coasting, s. Default 3.
    pub velocity_tau: f64,
    /// Squared Mahalanobis gate (3 dof, 99.9 %). Default 16.3.
    pub gate_chi2: f64,
    /// Euclidean gate for people, m (grows with coasting time at `max_speed`). Default 2.0.
    pub person_gate: f64,
    /// Euclidean gate for machines, m. Default 5.0.
    pub machine_gate: f64,
    /// Fastest plausible speed, m/s, for the growth of the gate while an object is unseen. Default 2.0.
    pub max_speed: f64,
    /// Cost bonus for the object a camera track is bound to (and penalty for others). Default 8.
    pub binding_weight: f64,
    /// Cost per second since an object was last seen (fresh objects win ties). Default 1.
    pub staleness_cost: f64,
    /// Cost weight of the appearance's cosine distance. Default 10.
    pub appearance_weight: f64,
    /// Cost weight of `ln det S − ln det R`, how much an object's own uncertainty spreads the
    /// observation's (`S` = the object's predicted position covariance + the observation's `R`).
    /// At 1 the cost is the pair's negative log-likelihood `d² + ln det S` up to a constant per
    /// observation, so an object unseen for a frame period, whose prediction has spread, does not
    /// win an observation only because its wide covariance shrinks `d²`. Default 0;
    /// [`FusionConfig::for_frame_period`] makes it 1 below [`LOW_FRAME_RATE`] (WILDTRACK at 2 Hz: IDF1 0.896 →
    /// 0.923, switches 113 → 74; with 20 % of boxes dropped and 5 px jitter, seeds 1–3, MOTA
    /// 0.85–0.87 → 0.89–0.90). At 10 fps it cost the synthetic site's seed 3 four switches (mean
    /// ATE 0.173 → 0.210 m), so video rates keep the plain Mahalanobis cost.
    pub uncertainty_cost: f64,
    /// An observation whose every pairing costs more than this starts a new object: the cost of a
    /// birth, against which the whole pairing cost (distance, likelihood, staleness, binding and
    /// appearance terms) competes. 0 turns it off: whatever passes the gates may pair, the default.
    /// [`FusionConfig::for_frame_period`] makes it `gate_chi2` below [`LOW_FRAME_RATE`], where the
    /// cost is a likelihood: there an object unseen for seconds, whose gate has grown, otherwise
    /// takes the newcomer who walks in near where it left (WILDTRACK at 2 Hz, with the joint
    /// association of [`instant`]: IDF1 0.925 → 0.949; with 20 % of boxes dropped and 5 px jitter,
    /// seeds 1–3, 0.85–0.87 → 0.90–0.91). At 10 fps, where the binding and staleness terms dominate
    /// the cost, the same value cost the synthetic site's seed 3 half its MOTA (0.84 → 0.49).
    pub new_object_cost: f64,
    /// Observations before an object is confirmed (shown). Default 3.
    pub confirm_hits: u32,
    /// A tentative object not updated for this long is dropped, s. Default 1.0.
    pub tentative_timeout: f64,
    /// A confirmed object not updated for this long is still reported (as predicted), s. Default 0.4:
    /// longer coasting drifts past the 1 m a user would still call the same place. Not raised to the
    /// frame period at low rates: when every camera's frame of the next instant missed an object, it
    /// most likely left (WILDTRACK at 2 Hz, one period of coasting: 391 false positives against 150,
    /// MOTA 0.90 against 0.94).
    pub report_coast: f64,
    /// An object not updated for this long is reported as `predicted`, s. Default 0.25.
    pub predicted_after: f64,
    /// Confirmed objects are kept for re-entry this long after they were last seen, s. Default 10.
    pub max_lost: f64,
    /// The Euclidean gate of an unseen object widens at `max_speed` for at most this long, s.
    /// Default 1.5 (on WILDTRACK, unbounded widening let newcomers take the ids of people who had
    /// left: IDF1 0.43 against 0.72).
    pub gate_growth_time: f64,
    /// Rays within this time of each other are intersected, s. Default 0.06.
    pub sync_window: f64,
    /// Minimum angle between rays to triangulate, degrees. Default 10.
    pub min_triangulation_angle_deg: f64,
    /// Two objects closer than this count as close for a merge (see [`merge`]), m. Default 0.5.
    pub merge_distance: f64,
    /// Up to this far apart, two objects also count as close when their positions agree within
    /// their uncertainties (`merge_chi2`): one far-away worker placed twice along two cameras'
    /// grazing rays, m. Default 1.5.
    pub merge_max_distance: f64,
    /// Squared Mahalanobis distance (2 dof, ground plane) of two objects' positions under both
    /// covariances below which they agree. Default 6.0 (95 %; 0 turns the rule off, which costs the
    /// synthetic site's seed 3 MOTA 0.82 → 0.79).
    pub merge_chi2: f64,
    /// How long two objects must stay close, never seen apart by one camera, before they merge, s.
    /// Default 0.2 (synthetic site seed 3: MOTA 0.82 against 0.77 at 0.5 s; WILDTRACK unchanged).
    pub merge_time: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            person_accel: 0.3,
            machine_accel: 0.3,
            vertical_accel: 0.1,
            speed_std: 1.5,
            coast_after: 0.5,
            velocity_tau: 3.0,
            gate_chi2: 16.3,
            person_gate: 2.0,
            machine_gate: 5.0,
            max_speed: 2.0,
            binding_weight: 8.0,
            staleness_cost: 1.0,
            appearance_weight: 10.0,
            uncertainty_cost: 0.0,
            new_object_cost: 0.0,
            confirm_hits: 3,
            tentative_timeout: 1.0,
            report_coast: 0.4,
            predicted_after: 0.25,
            max_lost: 10.0,
            gate_growth_time: 1.5,
            sync_window: 0.06,
            min_triangulation_angle_deg: 10.0,
            merge_distance: 0.5,
            merge_max_distance: 1.5,
            merge_chi2: 6.0,
            merge_time: 0.2,
        }
    }
}

/// Frames per second below which cameras count as low-rate: people move about a box width between
/// frames, so the per-camera trackers link few boxes and fusion works from 3D evidence alone (see
/// [`FusionConfig::for_frame_period`] and `PipelineConfig::fuse_unconfirmed`).
pub const LOW_FRAME_RATE: f64 = 5.0;

impl FusionConfig {
    /// Scales the time constants that are counted in frames to a camera frame period (2 Hz WILDTRACK
    /// annotations need longer windows than 10 fps video) and the trust in camera-track bindings;
    /// below [`LOW_FRAME_RATE`] it also turns on the likelihood cost ([`FusionConfig::uncertainty_cost`])
    /// and the cost of a new object ([`FusionConfig::new_object_cost`]).
    pub fn for_frame_period(mut self, period: f64) -> Self {
        if period.is_finite() && period > 0.0 {
            self.predicted_after = self.predicted_after.max(1.5 * period);
            self.coast_after = self.coast_after.max(2.5 * period);
            self.tentative_timeout = self.tentative_timeout.max(3.0 * period);
            self.sync_window = 0.6 * period;
            // Below ~10 fps people move a box width between frames and the per-camera tracker's
            // identities become guesses: let 3D evidence decide (WILDTRACK at 2 Hz: IDF1 0.73 with
            // the full binding weight, 0.82 without; the synthetic site at 10 fps wants it).
            self.binding_weight *= (0.1 / period).powi(2).min(1.0);
            if period * LOW_FRAME_RATE > 1.0 {
                self.uncertainty_cost = 1.0;
                self.new_object_cost = self.gate_chi2;
            }
        }
        self
    }

    /// `base` with the fields the TOML text names replaced (`person_gate = 1.5`); unknown keys,
    /// wrong types and out-of-range values are errors.
    pub fn from_toml_over(text: &str, base: &FusionConfig) -> Result<FusionConfig> {
        let cfg: FusionConfig = crate::config::toml_over(text, base)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value is finite and in range.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("person_accel", self.person_accel),
            ("machine_accel", self.machine_accel),
            ("vertical_accel", self.vertical_accel),
            ("speed_std", self.speed_std),
            ("velocity_tau", self.velocity_tau),
            ("gate_chi2", self.gate_chi2),
            ("person_gate", self.person_gate),
            ("machine_gate", self.machine_gate),
            ("max_speed", self.max_speed),
            ("tentative_timeout", self.tentative_timeout),
            ("report_coast", self.report_coast),
            ("predicted_after", self.predicted_after),
            ("max_lost", self.max_lost),
            ("gate_growth_time", self.gate_growth_time),
            ("merge_distance", self.merge_distance),
            ("merge_max_distance", self.merge_max_distance),
        ];
        for (n, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(TrackingError::Config(format!("fusion.{n} = {v} must be finite and > 0")));
            }
        }
        for (n, v) in [("coast_after", self.coast_after), ("binding_weight", self.binding_weight), ("staleness_cost", self.staleness_cost), ("appearance_weight", self.appearance_weight), ("uncertainty_cost", self.uncertainty_cost), ("new_object_cost", self.new_object_cost), ("sync_window", self.sync_window), ("min_triangulation_angle_deg", self.min_triangulation_angle_deg), ("merge_chi2", self.merge_chi2), ("merge_time", self.merge_time)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TrackingError::Config(format!("fusion.{n} = {v} must be finite and ≥ 0")));
            }
        }
        if self.merge_max_distance < self.merge_distance {
            return Err(TrackingError::Config(format!("fusion.merge_max_distance = {} must be at least merge_distance = {}", self.merge_max_distance, self.merge_distance)));
        }
        if self.confirm_hits == 0 {
            return Err(TrackingError::Config("fusion.confirm_hits must be at least 1".into()));
        }
        Ok(())
    }
}

/// One camera track's back-projected position at one frame.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Camera index (the caller's numbering).
    pub camera: usize,
    /// The camera tracker's track id.
    pub track: u64,
    /// Class name.
    pub class: String,
    /// The back-projection.
    pub point: GroundPoint,
    /// Appearance embedding, when the detector gives one.
    pub embedding: Option<Vec<f32>>,
}

/// An object as reported at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectEstimate {
    /// Global id.
    pub id: u64,
    /// Class name.
    pub class: String,
    /// Ground contact point, site frame.
    pub position: Point3<f64>,
    /// Its covariance, m².
    pub covariance: Matrix3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// See [`crate::io::objects::method`].
    pub method: &'static str,
    /// No camera saw it lately.
    pub predicted: bool,
    /// Only degraded positions lately.
    pub degraded: bool,
    /// `(camera, track)` that saw it lately.
    pub sources: Vec<(usize, u64)>,
}

/// Counters of what fusion did, for reports and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FusionStats {
    /// Observations fused.
    pub observations: u64,
    /// Objects started.
    pub created: u64,
    /// Duplicates merged.
    pub merged: u64,
    /// Re-entries (an object unseen for over `report_coast` seen again).
    pub reentries: u64,
    /// Updates that used triangulated rays.
    pub triangulated: u64,
    /// Camera-track bindings made or changed.
    pub rebinds: u64,
}

/// The per-site object store.
#[derive(Debug, Clone)]
pub struct Fusion {
    config: FusionConfig,
    objects: Vec<Object>,
    bindings: HashMap<(usize, u64), Binding>,
    /// Object pairs seen apart by one camera in one frame: never merged.
    distinct: std::collections::HashSet<(u64, u64)>,
    /// Object pairs close now, with the time they became close.
    close: HashMap<(u64, u64), f64>,
    next_id: u64,
    stats: FusionStats,
    /// Filtered states of confirmed objects after each frame, while recording.
    records: Option<Vec<FilterRecord>>,
}

impl Fusion {
    /// An empty store.
    pub fn new(config: FusionConfig) -> Result<Fusion> {
        config.validate()?;
        Ok(Fusion { config, objects: Vec::new(), bindings: HashMap::new(), distinct: Default::default(), close: HashMap::new(), next_id: 1, stats: FusionStats::default(), records: None })
    }

    /// The configuration.
    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// What fusion did so far.
    pub fn stats(&self) -> FusionStats {
        self.stats
    }

    /// Starts (or stops and discards) recording every confirmed object's filtered state after each
    /// frame, for [`smoother::Chains`]; collect them with [`Fusion::take_records`].
    pub fn record_states(&mut self, on: bool) {
        self.records = on.then(Vec::new);
    }

    /// The states recorded since the last call (empty when not recording).
    pub fn take_records(&mut self) -> Vec<FilterRecord> {
        self.records.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// The process model that predicts object `o` to `t`: coasting objects slow down.
    fn process(&self, o: &Object, t: f64) -> Process {
        let cfg = &self.config;
        let velocity_tau = if t - o.last_seen > cfg.coast_after { cfg.velocity_tau } else { f64::INFINITY };
        let q_h = if o.family == Family::Person { cfg.person_accel } else { cfg.machine_accel };
        Process { q_h, q_v: cfg.vertical_accel, velocity_tau }
    }

    /// Fuses the observations of one camera frame taken at `t`.
    pub fn update(&mut self, camera: usize, t: f64, observations: &[Observation]) {
        self.update_instant(t, &[(camera, observations)]);
    }

    /// Fuses the frames several cameras took at the same instant `t` (synchronised cameras), each
    /// camera's assignment decided with the others' evidence of the instant ([`instant`]). One
    /// frame is the same as [`Fusion::update`].
    pub fn update_instant(&mut self, t: f64, frames: &[(usize, &[Observation])]) {
        if !t.is_finite() {
            return;
        }
        let cfg = self.config;
        let processes: Vec<(u64, Process)> = self.objects.iter().map(|o| (o.id, self.process(o, t))).collect();
        for (o, (_, process)) in self.objects.iter_mut().zip(&processes) {
            o.filter = o.filter.predicted_by(t, process);
        }
        let valid: Vec<instant::CameraObservations> = frames
            .iter()
            .map(|(camera, observations)| {
                let finite = |o: &&Observation| o.point.position.coords.iter().all(|v| v.is_finite()) && o.point.covariance.iter().all(|v| v.is_finite());
                (*camera, observations.iter().filter(finite).collect())
            })
            .collect();
        let plans = instant::joint_matches(&cfg, &self.objects, &self.bindings, t, &valid);
        let joint = valid.len() > 1;
        for ((camera, observations), matches) in valid.iter().zip(plans) {
            self.fuse_frame(*camera, t, observations, matches, joint);
        }
        self.expire(t);
        merge::merge_duplicates(self, t);
        if let Some(records) = &mut self.records {
            let process_of: HashMap<u64, Process> = processes.into_iter().collect();
            for o in self.objects.iter().filter(|o| o.confirmed) {
                // An object born in this frame has no earlier state: its model is never used.
                let process = process_of.get(&o.id).copied().unwrap_or(Process { q_h: 0.0, q_v: 0.0, velocity_tau: f64::INFINITY });
                records.push(FilterRecord { id: o.id, filter: o.filter.clone(), process });
            }
        }
    }

    /// Fuses one camera's observations into the objects `matches` pairs them with; the rest, when
    /// the frame is one of an instant's several (`joint`), may still join an object this camera has
    /// not matched (other cameras of the instant have moved it, or started it), and otherwise start
    /// objects.
    fn fuse_frame(&mut self, camera: usize, t: f64, observations: &[&Observation], matches: Vec<(usize, usize)>, joint: bool) {
        let cfg = self.config;
        let mut used = vec![false; observations.len()];
        let mut matched_objects = Vec::new();
        for (i, j) in matches {
            used[i] = true;
            matched_objects.push(self.objects[j].id);
            self.fuse_into(j, camera, t, observations[i]);
        }
        if joint && used.iter().any(|u| !u) {
            let left: Vec<usize> = (0..observations.len()).filter(|&i| !used[i]).collect();
            let left_obs: Vec<&Observation> = left.iter().map(|&i| observations[i]).collect();
            let taken = matched_objects.clone();
            let objects = &self.objects;
            let late = associate::associate_among(&cfg, objects, &self.bindings, camera, t, &left_obs, |j| !taken.contains(&objects[j].id));
            for (l, j) in late {
                used[left[l]] = true;
                matched_objects.push(self.objects[j].id);
                self.fuse_into(j, camera, t, left_obs[l]);
            }
        }
        for (i, obs) in observations.iter().enumerate() {
            // A degraded position (feet hidden, placed by the upper body) may refine an object but
            // not start one: alone it is too often a few metres off, and a wrong birth costs an
            // identity later.
            if !used[i] && obs.point.degraded.is_none() {
                let id = self.next_id;
                self.next_id += 1;
                let mut o = Object::new(id, &obs.class, t, &obs.point.position, &obs.point.covariance, cfg.speed_std);
                o.last_method = obs.point.method;
                o.last_good = t;
                o.recent.push((camera, obs.track, t));
                if let Some(e) = &obs.embedding {
                    o.saw_appearance(e, 0.9);
                }
                self.objects.push(o);
                self.stats.created += 1;
                matched_objects.push(id);
                self.bind(camera, obs.track, id);
            }
        }
        self.stats.observations += observations.len() as u64;
        for (a, &ida) in matched_objects.iter().enumerate() {
            for &idb in &matched_objects[a + 1..] {
                self.distinct.insert((ida.min(idb), ida.max(idb)));
            }
        }
    }

    fn bind(&mut self, camera: usize, track: u64, object: u64) {
        if self.bindings.entry((camera, track)).or_default().assigned(object) {
            self.stats.rebinds += 1;
        }
    }

    fn fuse_into(&mut self, j: usize, camera: usize, t: f64, obs: &Observation) {
        let cfg = self.config;
        let o = &mut self.objects[j];
        if t - o.last_seen > cfg.report_coast && o.confirmed {
            self.stats.reentries += 1;
        }
        let (mut z, mut r, mut how) = (obs.point.position, obs.point.covariance, obs.point.method);
        if let Some((origin, direction)) = obs.point.ray {
            o.saw_ray(camera, t, WeightedRay { origin, direction, std: obs.point.ray_std });
            let rays = o.rays_at(t, cfg.sync_window, &o.filter.velocity());
            // The rays are used when they add something: this frame's map hit is degraded, or
            // their intersection is much sharper than it (on flat, well-mapped ground the hit is
            // better, and re-using the other cameras' rays only double counts them).
            if let Some((x, a_inv)) = triangulate::triangulate(&rays, cfg.min_triangulation_angle_deg.to_radians())
                .filter(|(_, a_inv)| obs.point.degraded.is_some() || a_inv.trace() < 0.25 * r.trace())
            {
                // Covariance intersection with ω = ½: consistent whatever the correlation of the two
                // estimates (they share this camera's pixel).
                if let (Some(ri), Some(ai)) = (r.try_inverse(), a_inv.try_inverse()) {
                    let info = (ri + ai) * 0.5;
                    if let Some(rc) = info.try_inverse() {
                        z = Point3::from(rc * (ri * z.coords + ai * x.coords) * 0.5);
                        how = method::TRIANGULATED;
                        self.stats.triangulated += 1;
                        r = rc;
                    }
                }
            }
        }
        o.filter.update(&z, &r);
        o.hits += 1;
        if o.hits >= cfg.confirm_hits {
            o.confirmed = true;
        }
        o.last_seen = t;
        if obs.point.degraded.is_none() {
            o.last_good = t;
        }
        o.last_method = how;
        o.saw_class(&obs.class);
        if let Some(e) = &obs.embedding {
            o.saw_appearance(e, 0.9);
        }
        o.recent.retain(|s| t - s.2 <= cfg.predicted_after && !(s.0 == camera && s.1 == obs.track));
        o.recent.push((camera, obs.track, t));
        let id = o.id;
        self.bind(camera, obs.track, id);
    }

    fn expire(&mut self, t: f64) {
        let cfg = self.config;
        let gone: Vec<u64> = self
            .objects
            .iter()
            .filter(|o| if o.confirmed { t - o.last_seen > cfg.max_lost } else { t - o.last_seen > cfg.tentative_timeout })
            .map(|o| o.id)
            .collect();
        if gone.is_empty() {
            return;
        }
        self.objects.retain(|o| !gone.contains(&o.id));
        for id in gone {
            self.forget(id, None);
        }
    }

    /// Drops every reference to object `id`, handing camera-track evidence to `to`.
    pub(crate) fn forget(&mut self, id: u64, to: Option<u64>) {
        for b in self.bindings.values_mut() {
            b.rename(id, to);
        }
        self.distinct.retain(|p| p.0 != id && p.1 != id);
        self.close.retain(|p, _| p.0 != id && p.1 != id);
    }

    /// Forgets the bindings of camera tracks that ended (the tracker removed them).
    pub fn tracks_ended(&mut self, camera: usize, tracks: &[u64]) {
        for t in tracks {
            self.bindings.remove(&(camera, *t));
        }
    }

    /// Every confirmed object considered present at `t` (predicted to `t`, without changing state).
    pub fn present(&self, t: f64) -> Vec<ObjectEstimate> {
        let cfg = self.config;
        let mut out: Vec<ObjectEstimate> = self
            .objects
            .iter()
            .filter(|o| o.confirmed && t - o.last_seen <= cfg.report_coast)
            .map(|o| {
                let f = o.filter.predicted_by(t, &self.process(o, t));
                let predicted = t - o.last_seen > cfg.predicted_after;
                ObjectEstimate {
                    id: o.id,
                    class: o.class().to_string(),
                    position: f.position(),
                    covariance: f.position_covariance(),
                    velocity: f.velocity(),
                    method: if predicted { method::PREDICTED } else { o.last_method },
                    predicted,
                    degraded: !predicted && t - o.last_good > cfg.predicted_after,
                    sources: if predicted { Vec::new() } else { o.recent.iter().filter(|s| t - s.2 <= cfg.predicted_after).map(|s| (s.0, s.1)).collect() },
                }
            })
            .collect();
        out.sort_by_key(|o| o.id);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backproject::GroundPoint;

    pub(super) fn obs(camera: usize, track: u64, x: f64, y: f64) -> Observation {
        let point = GroundPoint { position: Point3::new(x, y, 0.0), covariance: Matrix3::from_diagonal(&Vector3::new(0.01, 0.04, 0.0004)), method: method::RAYMARCH, degraded: None, ray: None, ray_std: 0.002 };
        Observation { camera, track, class: "person".into(), point, embedding: None }
    }

    #[test]
    fn one_walker_seen_by_two_cameras_is_one_object() {
        let mut f = Fusion::new(FusionConfig::default()).unwrap();
        for k in 0..50 {
            let t = k as f64 * 0.1;
            f.update(0, t, &[obs(0, 1, 1.2 * t, 0.0)]);
            f.update(1, t + 0.03, &[obs(1, 5, 1.2 * (t + 0.03) + 0.05, 0.02)]);
        }
        let p = f.present(4.93);
        assert_eq!(p.len(), 1, "{p:?} {:?}", f.stats());
        assert!((p[0].position.x - 1.2 * 4.93).abs() < 0.1, "{:?}", p[0].position);
        assert_eq!(p[0].sources.len(), 2);
    }

    #[test]
    fn two_walkers_who_meet_and_part_keep_their_identities() {
        // A walks east, B west, on lines 0.6 m apart; they pass at t = 5 s. Two cameras at 10 fps,
        // each with its own stable track per walker, 5 cm of noise.
        let mut f = Fusion::new(FusionConfig::default()).unwrap();
        let mut ids_a = std::collections::HashSet::new();
        let mut ids_b = std::collections::HashSet::new();
        let mut state = 7u64;
        let mut noise = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1
        };
        for k in 0..100 {
            let t = k as f64 * 0.1;
            let (ax, bx) = (-6.0 + 1.2 * t, 6.0 - 1.2 * t);
            for cam in 0..2 {
                let tc = t + 0.03 * cam as f64;
                let dt = 0.03 * cam as f64;
                f.update(cam, tc, &[obs(cam, 1, ax + 1.2 * dt + noise(), 0.0 + noise()), obs(cam, 2, bx - 1.2 * dt + noise(), 0.6 + noise())]);
            }
            for o in f.present(t + 0.03) {
                if o.position.y < 0.3 { ids_a.insert(o.id); } else { ids_b.insert(o.id); }
            }
        }
        assert_eq!(f.present(9.93).len(), 2);
        assert_eq!(ids_a.len(), 1, "A had ids {ids_a:?}");
        assert_eq!(ids_b.len(), 1, "B had ids {ids_b:?}");
        assert_ne!(ids_a, ids_b);
    }

    #[test]
    fn an_object_out_of_view_is_predicted_then_dropped_and_bad_config_is_refused() {
        let mut f = Fusion::new(FusionConfig::default()).unwrap();
        for k in 0..20 {
            f.update(0, k as f64 * 0.1, &[obs(0, 1, 1.0 * k as f64 * 0.1, 0.0)]);
        }
        let seen = f.present(1.9);
        assert!(!seen[0].predicted && seen[0].sources == vec![(0, 1)]);
        let coasting = f.present(2.2);
        assert!(coasting[0].predicted && coasting[0].method == method::PREDICTED && coasting[0].sources.is_empty());
        assert!(f.present(2.5).is_empty());
        let bad = FusionConfig { gate_chi2: f64::NAN, ..FusionConfig::default() };
        let tuned = FusionConfig::from_toml_over("person_gate = 1.5\nmerge_time = 0.2\n", &FusionConfig::default()).unwrap();
        assert_eq!((tuned.person_gate, tuned.merge_time, tuned.max_lost), (1.5, 0.2, FusionConfig::default().max_lost));
        assert!(FusionConfig::from_toml_over("person_gat = 1.5\n", &FusionConfig::default()).is_err(), "a typo is refused");
        assert!(FusionConfig::from_toml_over("person_gate = -1.0\n", &FusionConfig::default()).is_err(), "out of range is refused");
        assert!(FusionConfig::from_toml_over("person_gate = \"wide\"\n", &FusionConfig::default()).is_err());
        assert!(Fusion::new(bad).is_err());
        assert!(Fusion::new(FusionConfig { confirm_hits: 0, ..FusionConfig::default() }).is_err());
    }
}
