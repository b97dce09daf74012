//! Turning the pipeline's steps into [`FusedStep`]s: server object ids in place of the fusion's
//! counters, camera ids and names in place of indices, WGS84 beside the site frame.
//!
//! A live step gives new objects new ids. A smoothed revision only names objects that already have
//! one ([`smoothed_step`]): it revises what was stored, so an object the store never saw under an
//! id (a replay's warm-up, before its objects took their stored ids back) has nothing to revise.

use std::collections::HashMap;

use sitetwin_registration::geodesy::SiteFrame;
use sitetwin_tracking::multiview::Step;

use super::source::StoredObject;
use crate::twin::{FusedPosition, FusedStep, SourceRef};

/// An object id not seen for this long is forgotten (fusion never revives an id that old).
const FORGET_AFTER_S: f64 = 600.0;

/// The id map of one pipeline run.
#[derive(Debug, Default)]
pub struct ObjectIds {
    ids: HashMap<u64, (String, f64)>,
    last_sweep: f64,
}

impl ObjectIds {
    fn get(&mut self, fusion_id: u64, t: f64) -> String {
        let entry = self.ids.entry(fusion_id).or_insert_with(|| (crate::ids::new_id("obj"), t));
        entry.1 = t;
        entry.0.clone()
    }

    fn known(&self, fusion_id: u64) -> Option<String> {
        self.ids.get(&fusion_id).map(|(id, _)| id.clone())
    }

    /// Gives the objects of `step` the ids of the stored objects they coincide with (same class,
    /// nearest first, within `gate` metres): a replayed pipeline takes its identities back.
    pub fn adopt(&mut self, step: &Step, stored: &[StoredObject], gate: f64) -> usize {
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, o) in step.objects.iter().enumerate() {
            for (j, s) in stored.iter().enumerate() {
                let d =
                    ((o.position.x - s.position[0]).powi(2) + (o.position.y - s.position[1]).powi(2) + (o.position.z - s.position[2]).powi(2)).sqrt();
                if s.class == o.class && d <= gate {
                    pairs.push((d, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut used_o, mut used_s) = (vec![false; step.objects.len()], vec![false; stored.len()]);
        let mut adopted = 0;
        for (_, i, j) in pairs {
            if used_o[i] || used_s[j] {
                continue;
            }
            used_o[i] = true;
            used_s[j] = true;
            self.ids.insert(step.objects[i].id, (stored[j].id.clone(), step.t));
            adopted += 1;
        }
        adopted
    }

    fn sweep(&mut self, t: f64) {
        if t - self.last_sweep > FORGET_AFTER_S {
            self.ids.retain(|_, (_, seen)| t - *seen < FORGET_AFTER_S);
            self.last_sweep = t;
        }
    }
}

/// Camera `index` → (server id, name), as the pipeline numbers its cameras.
pub type CameraNames = [(String, String)];

/// Converts one step.
pub fn fused_step(site_id: &str, frame: &SiteFrame, map_version: Option<i64>, step: &Step, cameras: &CameraNames, ids: &mut ObjectIds) -> FusedStep {
    let fused = convert(site_id, frame, map_version, step, cameras, |o| Some(ids.get(o, step.t)));
    ids.sweep(step.t);
    fused
}

/// Converts a smoothed step, keeping only the objects that have a server id already; `None` when
/// none has.
pub fn smoothed_step(site_id: &str, frame: &SiteFrame, map_version: Option<i64>, step: &Step, cameras: &CameraNames, ids: &ObjectIds) -> Option<FusedStep> {
    let fused = convert(site_id, frame, map_version, step, cameras, |o| ids.known(o));
    (!fused.objects.is_empty()).then_some(fused)
}

fn convert(site_id: &str, frame: &SiteFrame, map_version: Option<i64>, step: &Step, cameras: &CameraNames, mut id: impl FnMut(u64) -> Option<String>) -> FusedStep {
    let objects = step
        .objects
        .iter()
        .filter_map(|o| {
            let id = id(o.id)?;
            let g = frame.to_geodetic(&o.position);
            let c = &o.covariance;
            Some(FusedPosition {
                id,
                class: o.class.clone(),
                position: [o.position.x, o.position.y, o.position.z],
                wgs84: [g.lat, g.lon, g.h],
                covariance: [[c[(0, 0)], c[(0, 1)], c[(0, 2)]], [c[(1, 0)], c[(1, 1)], c[(1, 2)]], [c[(2, 0)], c[(2, 1)], c[(2, 2)]]],
                velocity: [o.velocity.x, o.velocity.y, o.velocity.z],
                method: o.method.to_string(),
                predicted: o.predicted,
                degraded: o.degraded,
                sources: o
                    .sources
                    .iter()
                    .filter_map(|&(c, track)| cameras.get(c).map(|(id, name)| SourceRef { camera_id: id.clone(), camera: name.clone(), track }))
                    .collect(),
            })
        })
        .collect();
    FusedStep { site_id: site_id.to_string(), t: step.t, map_version, objects }
}
