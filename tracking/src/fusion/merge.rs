//! Duplicates: one person started twice (two cameras' first sightings did not gate together, e.g.
//! under a calibration bias) shows up as two objects that move together. Two objects merge once
//! they have stayed within `merge_distance` for `merge_frames` consecutive steps, were both seen
//! lately, and no camera ever saw both in one frame — the last rule is what keeps two workers who walk
//! side by side apart. The older id survives; the younger's position updates it and its camera
//! tracks' evidence moves over.

use super::object::Object;
use super::Fusion;

/// Looks for and merges duplicates after a step at `t`.
pub fn merge_duplicates(f: &mut Fusion, t: f64) {
    let cfg = f.config;
    let recent: Vec<usize> = (0..f.objects.len()).filter(|&i| t - f.objects[i].last_seen <= cfg.predicted_after).collect();
    let mut to_merge: Option<(u64, u64)> = None;
    let mut still_close = Vec::new();
    for (a, &i) in recent.iter().enumerate() {
        for &j in &recent[a + 1..] {
            let (oi, oj) = (&f.objects[i], &f.objects[j]);
            // Distance before the hash look-up: almost every pair is far apart.
            if oi.family != oj.family || (oi.filter.position() - oj.filter.position()).xy().norm() > cfg.merge_distance {
                continue;
            }
            let key = (oi.id.min(oj.id), oi.id.max(oj.id));
            if f.distinct.contains(&key) {
                continue;
            }
            still_close.push(key);
            let n = f.close.entry(key).or_insert(0);
            *n += 1;
            if *n >= cfg.merge_frames && to_merge.is_none() {
                let (keep, drop) = if (oi.first_seen, oi.id) <= (oj.first_seen, oj.id) { (oi.id, oj.id) } else { (oj.id, oi.id) };
                to_merge = Some((keep, drop));
            }
        }
    }
    f.close.retain(|k, _| still_close.contains(k));
    if let Some((keep, drop)) = to_merge {
        merge(f, keep, drop);
    }
}

fn merge(f: &mut Fusion, keep: u64, drop: u64) {
    let Some(di) = f.objects.iter().position(|o| o.id == drop) else { return };
    let gone: Object = f.objects.remove(di);
    let Some(k) = f.objects.iter_mut().find(|o| o.id == keep) else { return };
    k.filter.update(&gone.filter.position(), &gone.filter.position_covariance());
    k.hits += gone.hits;
    k.confirmed |= gone.confirmed;
    k.first_seen = k.first_seen.min(gone.first_seen);
    if gone.last_seen > k.last_seen {
        k.last_seen = gone.last_seen;
        k.last_method = gone.last_method;
    }
    k.last_good = k.last_good.max(gone.last_good);
    for (c, n) in &gone.classes {
        for _ in 0..*n {
            k.saw_class(c);
        }
    }
    for s in gone.recent {
        if !k.recent.iter().any(|r| r.0 == s.0 && r.1 == s.1) {
            k.recent.push(s);
        }
    }
    for r in gone.rays {
        if !k.rays.iter().any(|x| x.camera == r.camera && x.t >= r.t) {
            k.saw_ray(r.camera, r.t, r.ray);
        }
    }
    f.forget(drop, Some(keep));
    f.stats.merged += 1;
}
